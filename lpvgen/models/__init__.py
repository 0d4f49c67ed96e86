"""Continuous-time plant models that a spec can name with ``[plant] model = "..."``."""

from lpvgen.models.t_pendulum import TPendulumParameters, dynamics, linearise, outputs, poles

__all__ = ["TPendulumParameters", "dynamics", "linearise", "outputs", "poles"]
