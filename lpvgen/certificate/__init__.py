"""What is proved of a controller, and how.

The BRL, the exact-plant continuum proof, fresh Lyapunov matrices, the schedule (interval ahead or
behind), quantised and emitted controllers, ``verify``, the LTI bounds.
"""
