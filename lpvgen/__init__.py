"""lpvgen: sampling-period-dependent polytopic LPV H∞ controllers, emitted as embedded C99.

The Python API (README, "Python API")::

    import lpvgen
    spec = lpvgen.Spec.tracking(plant, h=(1e-3, 3e-3), tracked=["angle"], inputs=[...], outputs=[...])
    design = lpvgen.design(spec)            # a Spec, or the path of a TOML spec
    lpvgen.emit(design, "out/c")            # C99 sources

``lpvgen.design`` and ``lpvgen.emit`` are the modules of those names, made callable (see
:mod:`lpvgen.callable_module`); ``lpvgen.Design`` is the design class. The heavy modules (cvxpy)
are imported on first use.
"""

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from .errors import InfeasibleError, LpvgenError, NotCertifiedError, SpecError
from .signals import Signal, Signals
from .spec import Spec, load_spec, parse_spec

try:
    __version__ = version("lpvgen")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"

#: Names imported on first use: attribute -> (module, attribute in it, or None for the module itself).
_LAZY = {
    "design": ("lpvgen.design", None),
    "emit": ("lpvgen.emit", None),
    "Design": ("lpvgen.design_record", "Design"),
    "LPVController": ("lpvgen.controller", "LPVController"),
    "simulate": ("lpvgen.simulate", None),
    "analysis": ("lpvgen.analysis", None),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'lpvgen' has no attribute {name!r}")
    module_name, attribute = _LAZY[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name != module_name:
            raise
        raise AttributeError(f"module 'lpvgen' has no attribute {name!r} ({module_name} is not installed)") \
            from None
    return module if attribute is None else getattr(module, attribute)


__all__ = ["Design", "InfeasibleError", "LPVController", "LpvgenError", "NotCertifiedError", "Signal",
           "Signals", "Spec", "SpecError", "__version__", "analysis", "design", "emit", "load_spec",
           "parse_spec", "simulate"]
