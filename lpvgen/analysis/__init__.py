"""The analysis side of lpvgen: closed-loop simulation, frequency responses, measured claims, the report.

Generic for any plant: names, units and actuator limits come from ``design.spec.signals``.

One call from a design to a closed-loop run::

    import lpvgen.analysis as analysis
    result = analysis.simulate(design, profile=analysis.sine_period(1e-3, 3e-3), duration=60.0)
    result.to_csv("run.csv"); result.plot("run.png")

Building blocks, one module each: :mod:`~lpvgen.analysis.profiles` (period profiles),
:mod:`~lpvgen.analysis.references`, :mod:`~lpvgen.analysis.plants`, :mod:`~lpvgen.analysis.loop` (the
sampled-data loop of any plant and controller), :mod:`~lpvgen.analysis.result`,
:mod:`~lpvgen.analysis.closed_loop` (the loop of a design), :mod:`~lpvgen.analysis.metrics`,
:mod:`~lpvgen.analysis.frequency` (Fig. 6), :mod:`~lpvgen.analysis.settings`,
:mod:`~lpvgen.analysis.scenarios`, :mod:`~lpvgen.analysis.claims`, :mod:`~lpvgen.analysis.figures`,
:mod:`~lpvgen.analysis.summary` and :mod:`~lpvgen.analysis.report` (``lpvgen report``). The co-simulation
(``lpvgen cosim``) is the package :mod:`lpvgen.cosim`, above this one (it runs the generated C).

Importing this package is cheap: every name below is loaded from its module on first use.
"""

import importlib

#: Public name -> module (under lpvgen.analysis) that defines it.
_EXPORTS = {
    # period profiles
    "PeriodProfile": "profiles", "constant_period": "profiles", "sine_period": "profiles",
    "square_period": "profiles", "random_period": "profiles", "jitter_period": "profiles",
    "profile_by_name": "profiles", "sample_schedule": "profiles",
    # references
    "square_reference": "references", "SquareReference": "references",
    # plants
    "LinearPlant": "plants", "NonlinearPlant": "plants", "RungeKuttaPlant": "plants",
    "linear_plant": "plants", "nonlinear_plant": "plants", "plant_for": "plants",
    "model_plant": "plants",
    # the loop
    "Quantisation": "loop", "run_loop": "loop", "SimulationResult": "result",
    "simulate": "closed_loop", "ScheduleOnChange": "closed_loop",
    # evaluation
    "settling_time": "metrics", "max_control_increment": "metrics", "is_bounded": "metrics",
    "sensitivities": "frequency", "sensitivity_bandwidth": "frequency",
    "ScenarioSettings": "settings", "run_scenarios": "scenarios",
    "measure_claims": "claims", "claims_hold": "claims", "failed_claims": "claims",
    "response_figure": "figures", "write_report": "report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lpvgen.analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"lpvgen.analysis.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
