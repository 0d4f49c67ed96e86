"""The fixed-point PIL driver, ``benchmarks/pil/run_pil_fixed.py``, loaded once as a module for the tests.

benchmarks/ is not a package, so the tests load the script by its path; :func:`run_pil_fixed` does it
the one way (the module is registered as ``run_pil_fixed`` so that its dataclasses resolve).
"""

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def run_pil_fixed() -> ModuleType:
    """``benchmarks/pil/run_pil_fixed.py`` as the module ``run_pil_fixed`` (loaded on the first call)."""
    if "run_pil_fixed" in sys.modules:
        return sys.modules["run_pil_fixed"]
    spec = importlib.util.spec_from_file_location("run_pil_fixed", ROOT / "benchmarks" / "pil" / "run_pil_fixed.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["run_pil_fixed"] = module
    spec.loader.exec_module(module)
    return module
