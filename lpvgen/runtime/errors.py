"""Typed errors of lpvgen; the CLI turns each into one line and an exit code."""


class LpvgenError(Exception):
    """Base class of every error lpvgen raises on purpose."""

    exit_code = 1


class SpecError(LpvgenError, ValueError):
    """Bad input. The message names the field and says how to fix it (exit code 2)."""

    exit_code = 2


class InfeasibleError(LpvgenError):
    """The synthesis problem has no solution, or the solver could not find one (exit code 3)."""

    exit_code = 3


class LmiFailedError(InfeasibleError):
    """No solver produced a verified solution of the synthesis LMIs (exit code 3).

    Raised by :func:`lpvgen.synthesis.lmi.synthesise`; the design loop tries the solver's other Lyapunov
    bounds,
    then the fixed-γ bisection (lpvgen.synthesis.gamma_bisection).

    Attributes
    ----------
    failed_bounds : tuple of (str, float)
        The ``(solver, ρ)`` pairs whose γ minimisation failed its check, for the design loop to pass
        on in :attr:`lpvgen.synthesis.lmi.LmiOptions.failed_bounds`; empty when none was tried.
    """

    def __init__(self, message: str, failed_bounds: tuple[tuple[str, float], ...] = ()) -> None:
        super().__init__(message)
        self.failed_bounds = tuple(failed_bounds)


class NotCertifiedError(LpvgenError):
    """A controller was computed but failed the independent certificate (exit code 3)."""

    exit_code = 3


# ----------------------------------------------------------------- honest failure reasons
class NumericalFailureError(InfeasibleError):
    """No solver produced a checked solution, but nothing proves the problem infeasible (exit code 3).

    The message names the LTI lower bound, the condition numbers seen and what was tried. (lpvgen
    calls a synthesis "infeasible" only on a checked infeasibility certificate: every plant that
    passes A3 has a finite LTI optimum; see lpvgen.pipeline.failure.)
    """

    exit_code = 3
