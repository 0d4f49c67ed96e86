"""Specs written from Python: the TOML text behind :meth:`Spec.tracking` and :meth:`Spec.general`.

A builder writes the TOML that a user would write (docs/spec.md); the Spec methods parse it with
:func:`lpvgen.spec.document.parse_spec`, so a spec made in Python is checked by the same code, carries its
verbatim text (``spec.to_toml()``), and has the same sha256 as that text saved and loaded again:
``load_spec(path)`` of ``spec.to_toml()`` gives the same design.json.
"""

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.signals import Signal

#: A signal as the builders take it: a name, a :class:`Signal`, or a mapping of name/unit/min/max.
SignalLike = str | Signal | Mapping[str, Any]


# ------------------------------------------------------------------------------------ TOML text
def _value(value: Any, what: str) -> str:
    """One TOML value: integers as such, floats by ``repr`` (exact), strings JSON-escaped, lists."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        number = float(value)
        if not math.isfinite(number):
            raise SpecError(f"{what} = {number!r}: must be finite")
        return repr(number)
    if isinstance(value, np.ndarray | list | tuple):
        return "[" + ", ".join(_value(v, what) for v in list(value)) + "]"
    raise SpecError(f"{what} = {value!r}: expected a number, a string or a list")


def toml_matrix(value: Any, what: str = "matrix") -> str:
    """A matrix as a TOML array of rows, every entry exact (``repr`` of its float).

    Parameters
    ----------
    value : array_like
        A 2-D matrix of numbers (a vector is one row).
    what : str
        The field it is written for, named in the error of a bad value.

    Returns
    -------
    str
        ``[[a, b], [c, d]]``.

    Raises
    ------
    SpecError
        When ``value`` is not a finite 2-D matrix of numbers.
    """
    try:
        matrix = np.atleast_2d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise SpecError(f"{what}: expected a matrix of numbers") from None
    if matrix.ndim != 2:
        raise SpecError(f"{what}: expected a 2-D matrix, got {matrix.ndim} dimensions")
    return _value(matrix.tolist(), what)


def _table(header: str, items: Mapping[str, Any], what: str) -> list[str]:
    lines = [header]
    for key, value in items.items():
        if value is not None:
            lines.append(f"{key} = {_value(value, f'{what}.{key}')}")
    return lines


def _signal_fields(signal: SignalLike, what: str) -> dict[str, Any]:
    if isinstance(signal, str):
        return {"name": signal}
    if isinstance(signal, Signal):
        return {"name": signal.name, "unit": signal.unit or None, "min": signal.min, "max": signal.max}
    if isinstance(signal, Mapping):
        return dict(signal)
    raise SpecError(f"{what} = {signal!r}: give a name, a lpvgen.Signal or a dict(name=…, unit=…, "
                    "min=…, max=…)")


def _signal_tables(place: str, signals: Sequence[SignalLike] | None) -> list[str]:
    if signals is None:
        return []
    if isinstance(signals, str | Signal | Mapping):
        signals = [signals]
    lines: list[str] = []
    for i, signal in enumerate(signals):
        lines += _table(f"[[{place}]]", _signal_fields(signal, f"{place}[{i}]"), f"{place}[{i}]")
    return lines


# ------------------------------------------------------------------------------------- plants
def _plant_matrices(plant: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of a continuous ``control.StateSpace`` or an (A, B, C[, D]) tuple."""
    if hasattr(plant, "A") and hasattr(plant, "dt"):
        if plant.dt not in (0, None):
            raise SpecError(f"plant: a discrete model (dt = {plant.dt!r}); give the continuous plant, "
                            "lpvgen discretises it at every period")
        return (np.asarray(plant.A, float), np.asarray(plant.B, float), np.asarray(plant.C, float),
                np.asarray(plant.D, float))
    if isinstance(plant, tuple | list) and len(plant) in (3, 4):
        A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in plant[:3])
        D = np.atleast_2d(np.asarray(plant[3], dtype=float)) if len(plant) == 4 else \
            np.zeros((C.shape[0], B.shape[1]))
        return A, B, C, D
    raise SpecError("plant: give a continuous control.StateSpace or a tuple (A, B, C) or (A, B, C, D)")


def _sampling_lines(h: Sequence[float], sampling: Mapping[str, Any]) -> list[str]:
    if not isinstance(h, tuple | list) or len(h) != 2:
        raise SpecError(f"h = {h!r}: give the period range as (h_min, h_max) in s")
    known = {"taylor_order", "polytope", "grid_periods", "h0", "tick_hz", "schedule"}
    unknown = sorted(set(sampling) - known)
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown sampling option; use taylor_order, polytope, grid_periods, "
                        "h0, tick_hz or schedule")
    return _table("[sampling]", {"h_min": h[0], "h_max": h[1], **sampling}, "sampling")


def _tracked_rows(tracked: Any, C: np.ndarray, outputs: Sequence[SignalLike] | None) -> str:
    """The rows of M as TOML; names of outputs stand for their rows of C."""
    items = [tracked] if isinstance(tracked, str) else tracked
    if isinstance(items, list | tuple) and items and all(isinstance(t, str) for t in items):
        names = [_signal_fields(s, "outputs")["name"] for s in (outputs or [])]
        rows = []
        for name in items:
            if name not in names:
                raise SpecError(f"tracked = {name!r}: not one of the outputs {names}; name the outputs "
                                "(outputs=[…]) or give the rows of M over the state")
            rows.append(C[names.index(name)])
        return toml_matrix(rows, "tracked")
    return toml_matrix(tracked, "tracked")


def _synthesis_lines(synthesis: Mapping[str, Any] | None) -> list[str]:
    return _table("[synthesis]", dict(synthesis), "synthesis") if synthesis else []


def tracking_toml(plant: Any, h: Sequence[float], tracked: Any, *, name: str = "controller",
             inputs: Sequence[SignalLike] | None = None, outputs: Sequence[SignalLike] | None = None,
             tracked_names: Sequence[str] | None = None, weights: Mapping[str, Any] | None = None,
             input_disturbance: bool = True, filter_bandwidth: float | None = None,
             synthesis: Mapping[str, Any] | None = None, **sampling: Any) -> str:
    """A tracking spec (Fig. 4, eq. 43) from Python objects; see docs/spec.md for every key.

    Parameters
    ----------
    plant : control.StateSpace or tuple
        The continuous plant, ``control.StateSpace`` with ``dt = 0`` or ``(A, B, C)`` / ``(A, B, C, D)``.
    h : (float, float)
        ``(h_min, h_max)`` in s.
    tracked : array_like or sequence of str
        Rows of M over the state (eq. 44), or names of measured outputs to track (their rows of C).
    name : str
        Design name and C prefix.
    inputs, outputs : sequence of str, Signal or dict, optional
        ``[[plant.inputs]]`` and ``[[plant.outputs]]``: names, units, actuator limits of the inputs, ranges
        of the outputs.
    tracked_names : sequence of str, optional
        ``problem.tracked_names``.
    weights : mapping, optional
        ``M_S``, ``eps_S``, ``w_S_max`` (``[weights.error]``) and ``M_U`` (``[weights.control]``).
    input_disturbance : bool
        ``problem.input_disturbance``.
    filter_bandwidth : float, optional
        ``problem.input_filter.bandwidth`` (rad/s at h_min).
    synthesis : mapping, optional
        ``[synthesis]`` keys.
    **sampling
        ``taylor_order``, ``polytope``, ``grid_periods``, ``h0``, ``tick_hz``.

    Returns
    -------
    str
        The TOML text of the spec; :meth:`Spec.tracking` parses it (``spec.to_toml()`` gives it back).

    Raises
    ------
    SpecError
        On anything the TOML spec would refuse, or a plant that is not continuous.
    """
    A, B, C, D = _plant_matrices(plant)
    weights = dict(weights or {})
    control_weight = {"M_U": weights.pop("M_U", None)}
    unknown = sorted(set(weights) - {"M_S", "eps_S", "w_S_max"})
    if unknown:
        raise SpecError(f"weights.{unknown[0]}: unknown weight; use M_S, eps_S, w_S_max, M_U")
    tracked_text = _tracked_rows(tracked, C, outputs)
    lines = [f"name = {_value(name, 'name')}", "", "[plant]", f"A = {toml_matrix(A, 'plant.A')}",
             f"B = {toml_matrix(B, 'plant.B')}", f"C = {toml_matrix(C, 'plant.C')}"]
    if np.any(D != 0.0):
        lines.append(f"D = {toml_matrix(D, 'plant.D')}")
    lines += _signal_tables("plant.inputs", inputs) + _signal_tables("plant.outputs", outputs)
    lines += [""] + _sampling_lines(h, sampling)
    lines += ["", "[problem]", 'kind = "tracking"', f"tracked = {tracked_text}",
              f"input_disturbance = {_value(input_disturbance, 'input_disturbance')}"]
    if tracked_names is not None:
        lines.append(f"tracked_names = {_value(list(tracked_names), 'tracked_names')}")
    if filter_bandwidth is not None:
        lines += _table("[problem.input_filter]", {"bandwidth": filter_bandwidth}, "problem.input_filter")
    if weights:
        lines += [""] + _table("[weights.error]", weights, "weights.error")
    if control_weight["M_U"] is not None:
        lines += [""] + _table("[weights.control]", control_weight, "weights.control")
    lines += _synthesis_lines(synthesis)
    return "\n".join(lines) + "\n"


def general_toml(plant: Any, h: Sequence[float], *, num_w: int, num_z: int, name: str = "controller",
            inputs: Sequence[SignalLike] | None = None, outputs: Sequence[SignalLike] | None = None,
            w: Sequence[SignalLike] | None = None, z: Sequence[SignalLike] | None = None,
            input_weights: Sequence[Mapping[str, Any]] | None = None,
            output_weights: Sequence[Mapping[str, Any]] | None = None, filter_bandwidth: float | None = None,
            synthesis: Mapping[str, Any] | None = None, **sampling: Any) -> str:
    """A general-kind spec (Fig. 2) from Python objects; see docs/spec.md.

    Parameters
    ----------
    plant : control.StateSpace or tuple
        The continuous generalised plant with inputs ``[w; u]`` and outputs ``[z; y]``, as a
        ``control.StateSpace`` (dt = 0) or ``(A, B, C, D)`` partitioned the same way.
    h : (float, float)
        ``(h_min, h_max)`` in s.
    num_w, num_z : int
        How many of the plant's inputs are w (the rest are u) and of its outputs are z (the rest y).
    name : str
        Design name and C prefix.
    inputs, outputs, w, z : sequence of str, Signal or dict, optional
        Names and units of u (with limits), y, w and z.
    input_weights, output_weights : sequence of mapping, optional
        ``[[weights.input]]`` / ``[[weights.output]]`` (gain, zeros, poles, constant_num, constant_den).
    filter_bandwidth, synthesis, **sampling
        As for :func:`tracking`.

    Returns
    -------
    str
        The TOML text of the spec; :meth:`Spec.general` parses it.
    """
    A, B, C, D = _plant_matrices(plant)
    if not (0 < num_w < B.shape[1] and 0 < num_z < C.shape[0]):
        raise SpecError(f"num_w = {num_w}, num_z = {num_z}: the plant has {B.shape[1]} inputs [w; u] and "
                        f"{C.shape[0]} outputs [z; y]; each part needs at least one")
    blocks = {"Bw": B[:, :num_w], "Bu": B[:, num_w:], "Cz": C[:num_z], "Cy": C[num_z:],
              "Dzw": D[:num_z, :num_w], "Dzu": D[:num_z, num_w:], "Dyw": D[num_z:, :num_w],
              "Dyu": D[num_z:, num_w:]}
    lines = [f"name = {_value(name, 'name')}", "", "[plant]", f"A = {toml_matrix(A, 'plant.A')}"]
    lines += [f"{key} = {toml_matrix(value, f'plant.{key}')}" for key, value in blocks.items()
              if key in ("Bw", "Bu", "Cz", "Cy") or np.any(value != 0.0)]
    lines += _signal_tables("plant.inputs", inputs) + _signal_tables("plant.outputs", outputs)
    lines += [""] + _sampling_lines(h, sampling)
    lines += ["", "[problem]", 'kind = "general"']
    if filter_bandwidth is not None:
        lines += _table("[problem.input_filter]", {"bandwidth": filter_bandwidth}, "problem.input_filter")
    lines += _signal_tables("problem.w", w) + _signal_tables("problem.z", z)
    for place, weights in (("weights.input", input_weights), ("weights.output", output_weights)):
        for i, weight in enumerate(weights or []):
            lines += _table(f"[[{place}]]", dict(weight), f"{place}[{i}]")
    lines += _synthesis_lines(synthesis)
    return "\n".join(lines) + "\n"
