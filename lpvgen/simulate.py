"""Compatibility names for code written against the former ``lpvgen.simulate`` module.

The simulator now lives in :mod:`lpvgen.analysis` (profiles, plants, the loop, the result); new code
should import from there. Only re-exports here, no logic.
"""

from .analysis.loop import Quantisation  # noqa: F401
from .analysis.loop import run_loop as simulate  # noqa: F401
from .analysis.metrics import is_bounded, max_control_increment, settling_time  # noqa: F401
from .analysis.plants import LinearPlant, NonlinearPlant  # noqa: F401
from .analysis.profiles import (  # noqa: F401
    ConstantPeriod,
    JitterPeriod,
    PeriodProfile,
    RandomPeriod,
    SinePeriod,
    SquarePeriod,
    sample_schedule,
)
from .analysis.profiles import constant_period as constant  # noqa: F401
from .analysis.profiles import jitter_period as jitter  # noqa: F401
from .analysis.profiles import random_period as random  # noqa: F401
from .analysis.profiles import sine_period as sine  # noqa: F401
from .analysis.profiles import square_period as square  # noqa: F401
from .analysis.references import SquareReference, square_reference  # noqa: F401
from .analysis.result import SimulationResult  # noqa: F401
