"""``lpvgen cosim``: the generated C as a task on a scheduled, loaded CPU (SimPy), with its outputs.

``lpvgen.cosim.cosim(scenario, design=None) -> CosimResult`` runs it from Python.
"""


def cosim(*args, **kwargs):
    """:func:`lpvgen.cosim.run.cosim`, imported on first use (SimPy and the C build are not cheap)."""
    from lpvgen.cosim.run import cosim as run

    return run(*args, **kwargs)
