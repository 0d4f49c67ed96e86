"""What the report runs: the reference, the period profiles and the criteria of the measured claims."""

import importlib
from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class ScenarioSettings:
    """The reference, the period profiles and the criteria of the measured claims.

    Attributes
    ----------
    amplitude : float
        Level of the square reference on every tracked signal, in its unit. Generic default 1; a
        named model may give its own (``SCENARIO_SETTINGS`` of ``lpvgen.models.<name>``), see
        :meth:`for_design`.
    reference_period_s : float
        Period of the reference (s). The settling time is measured on the step at half of it,
        from +A to −A, after the first step (0 → +A) has settled.
    sine_omega : float
        Frequency of the sinusoidal period profile (rad/s), 0.15 as in Fig. 7.
    square_period_s : float
        Period of the square period profile (s): h_min for 12 s, then h_max for 12 s. 24 s keeps
        the period switches (12, 24, 36, 48 s) at least 2 s away from the reference steps (every
        10 s), so a switch transient is not hidden under a reference step.
    random_hold_s, random_seed : float, int
        Random period profile: a new uniform level every ``random_hold_s`` seconds.
    stability_duration_s : float
        Length of the sinusoidal, square and random runs (s).
    settling_band : float
        Relative half-width of the settling band (5 % of the step).
    bound_factor : float
        The loop counts as bounded if ``max|tracked| <= bound_factor·amplitude`` over the whole run.
    large_amplitude : float
        Amplitude of the extra run at constant h_max that probes the region of attraction
        (informational: not one of the paper's claims). Generic default 2.
    """

    amplitude: float = 1.0
    reference_period_s: float = 20.0
    sine_omega: float = 0.15
    square_period_s: float = 24.0
    random_hold_s: float = 0.5
    random_seed: int = 0
    stability_duration_s: float = 60.0
    settling_band: float = 0.05
    bound_factor: float = 2.0
    large_amplitude: float = 2.0

    @classmethod
    def for_design(cls, design) -> "ScenarioSettings":
        """The defaults, with the entries a named model (``plant.model``) sets in ``SCENARIO_SETTINGS``."""
        plant = design.spec.plant
        if plant is None or not plant.model:
            return cls()
        module = importlib.import_module(f"lpvgen.models.{plant.model}")
        overrides = dict(getattr(module, "SCENARIO_SETTINGS", {}))
        known = {item.name for item in fields(cls)}
        return replace(cls(), **{key: value for key, value in overrides.items() if key in known})
