"""Let a module be called like the function it is named after (``lpvgen.design(spec)``).

``lpvgen.design`` is both the module ``lpvgen/design.py`` and, in the README, a function. A
function of that name in ``lpvgen/__init__.py`` is replaced by the module as soon as anything
imports ``lpvgen.design`` (the import system sets the attribute), so instead the module itself is
made callable: ``lpvgen.design(spec)`` runs the pipeline, and ``lpvgen.design.Design``,
``from lpvgen.design import design`` and ``import lpvgen.design as d`` keep working.
"""

import sys
import types
from collections.abc import Callable
from typing import Any


def make_callable(module_name: str, function: Callable[..., Any]) -> None:
    """Make the module ``module_name`` callable: calling it calls ``function`` with the same arguments."""
    module = sys.modules[module_name]

    class CallableModule(types.ModuleType):
        __doc__ = module.__doc__

        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            return function(*args, **kwargs)

    CallableModule.__name__ = CallableModule.__qualname__ = f"callable module {module_name}"
    module.__class__ = CallableModule
