"""Analysis of designs: closed-loop runs, reports and the scheduler-in-the-loop co-simulation."""


def cosim(scenario, design=None):
    """Co-simulate a scenario's controllers under CPU load (see :func:`lpvgen.analysis.cosim_run.cosim`)."""
    from .cosim_run import cosim as _cosim

    return _cosim(scenario, design)


__all__ = ["cosim"]
