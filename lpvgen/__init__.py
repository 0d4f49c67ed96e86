"""lpvgen: sampling-period-dependent polytopic LPV H∞ controllers, emitted as embedded C99.

The Python API (README, "Python API")::

    import lpvgen
    spec = lpvgen.Spec.tracking(plant, h=(1e-3, 3e-3), tracked=["angle"], inputs=[...], outputs=[...])
    design = lpvgen.design(spec)            # a Spec, or the path of a TOML spec
    lpvgen.emit(design, "out/c")            # C99 sources

``lpvgen.design`` (:func:`lpvgen.pipeline.design.design`) and ``lpvgen.emit``
(:func:`lpvgen.codegen.emit.emit`) are functions; ``lpvgen.Design`` is the design class;
``lpvgen.simulate`` is :func:`lpvgen.analysis.simulate`. The heavy modules (cvxpy) are imported on
first use. The packages, in pipeline order (each imports only those before it): runtime, linear,
spec, models, solvers, synthesis, certificate, artifact, pipeline, analysis, codegen, cosim, cli.
"""

import importlib
from typing import Any

from lpvgen.runtime.errors import InfeasibleError, LpvgenError, NotCertifiedError, SpecError
from lpvgen.runtime.version import __version__
from lpvgen.spec.document import Spec, load_spec, parse_spec
from lpvgen.spec.signals import Signal, Signals

#: Names imported on first use: attribute -> (module, attribute in it, or None for the module itself).
_LAZY = {
    "design": ("lpvgen.pipeline.design", "design"),
    "emit": ("lpvgen.codegen.emit", "emit"),
    "Design": ("lpvgen.artifact.design_record", "Design"),
    "LPVController": ("lpvgen.synthesis.controller", "LPVController"),
    "simulate": ("lpvgen.analysis.closed_loop", "simulate"),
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
