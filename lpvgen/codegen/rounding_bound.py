"""A rounding-error bound of the generated C controller against its Python reference, along one run.

``lpvgen emit --check`` replays the same ``(h_k, v_k)`` into the compiled C and into the Python
reference (:class:`lpvgen.synthesis.controller.LPVController`, double precision). Both compute the same
real-valued controller; they differ only by rounding. :func:`rounding_bound` bounds that
difference at every step, from a first-order forward error analysis of what the C does
(``templates/c/{prefix}.c.j2``, ``c_runtime/lpv_runtime.h``) and of what the reference does, with
unit roundoff ``u = 2^-53`` (double) or ``2^-24`` (single) and ``γ_n = n u / (1 − n u)``:

* **inputs** (single precision only): ``h`` and ``v`` are rounded to float, ``|δh| ≤ u|h|``,
  ``|δv| ≤ u|v|``; near an end of the range the two may snap h differently, by at most the end
  tolerance (added there);
* **coordinates** α(h): the error of ``s = (h − h_min)·(1/δ_max)`` (reduced; the grid's ``M`` times it)
  or of ``s_j = ((h − h0)^j − lo_j)·(1/span_j)`` (full box), from the rounded h and literals, the
  subtraction, the running power and the product; that error moves α along the curve, to first
  order ``δα_i = Σ_j (∂α_i/∂s_j) δs_j``, plus the rounding ``ρ_i`` of α's own products (``γ_{2N}``
  relative to α_i or to the powers of s);
* **blend** ``Θ = Σ_i α_i T_i`` accumulated over the r vertices from vertex 0:
  ``|δΘ| ≤ Σ_j |Σ_i (∂α_i/∂s_j) T_i| |δs_j| + Σ_i |ρ_i| |T_i| + Σ_i (γ_(r−i+1) + u_T) |α_i| |T_i|``:
  the first term holds differences of the vertex tables (Σ_i ∂α_i/∂s_j = 0), far smaller than the
  tables where Θ varies little with h; ``u_T = u`` for the float tables (rounded from double), 0 for
  the double ones (written exactly);
* **matrix-vector products** over ``m = n_x + n_y`` columns, ``z = [x; v]``, each row summed left
  to right: ``|δ(Θ z)| ≤ |δΘ| |z| + Σ_c γ_(m−c+2) |Θ_c| |z_c|`` (γ_m for the first term), and the
  state update's last addition ``u |x⁺|``;
* **underflow**: half the subnormal spacing (:data:`UNDERFLOW`) per product that may land there.

These local errors enter the controller state: with ``e_k`` the state error,
``e_{k+1} = A_K(h_k) e_k + d_k`` with ``|d_k| ≤ b_k`` (the update's local bound), and the output error
is ``δu_k = C_K(h_k) e_k + f_k`` with ``|f_k| ≤ c_k``. So

    |δu_k| ≤ c_k + Σ_{j<k} |C_K(h_k) A_K(h_{k−1}) ⋯ A_K(h_{j+1})| b_j,

the controller's own gain from a rounding at step j to u at step k, summed in absolute value
(:func:`propagate`). The C side and the reference side are bounded alike (the reference with
``u = 2^-53``, exact inputs and literals) and added. The analysis is first order: products of two
rounding errors are left out, which the check's safety factor (:data:`lpvgen.codegen.check.SAFETY_FACTOR`)
covers. Clamping u to its limits is 1-Lipschitz, so the bound holds for the clamped u as well.
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.synthesis.controller import (
    FLAG_STATE_OVERFLOW,
    FLAG_U_SATURATED,
    FLAG_Y_NOT_FINITE,
    LPVController,
    period_end_tolerance,
)

#: Unit roundoff per precision: half a unit in the last place of 1.
UNIT_ROUNDOFF = {"double": 2.0 ** -53, "single": 2.0 ** -24}
#: Absolute error of a product that lands among the subnormals: half their spacing (gradual underflow,
#: ``fl(x·y) = x·y (1 + δ) + η``, ``|η| ≤`` this).
UNDERFLOW = {"double": 2.0 ** -1075, "single": 2.0 ** -150}


def gamma(n: int | float, u: float) -> float:
    """``γ_n = n u / (1 − n u)``, the bound of n successive roundings (Higham, §3.1)."""
    return n * u / (1.0 - n * u)


@dataclass(frozen=True)
class ReferenceRun:
    """The reference controller's quantities along a replayed run, step by step (K steps).

    Attributes
    ----------
    h : ndarray, shape (K,)
        The period each step was scheduled at (after clamping), s.
    alpha : ndarray, shape (K, r)
        α(h_k).
    z : ndarray, shape (K, n_x + n_y)
        ``[x_k; v_k]``: the state before the step and the controller inputs.
    x_next : ndarray, shape (K, n_x)
        The state after the step's update.
    updated : ndarray of bool, shape (K,)
        Whether the step updated the state (not skipped for a non-finite input or an overflow).
    u_raw : ndarray, shape (K, n_u)
        ``u = C x + D v`` before the clamp to the actuator limits.
    u : ndarray, shape (K, n_u)
        u as the reference returns it (clamped).
    flags : ndarray of int, shape (K,)
        The flags of the step (set_period's, OR-ed with the output's and the update's).
    """

    h: np.ndarray
    alpha: np.ndarray
    z: np.ndarray
    x_next: np.ndarray
    updated: np.ndarray
    u_raw: np.ndarray
    u: np.ndarray
    flags: np.ndarray


def reference_run(controller: LPVController, h: np.ndarray, v: np.ndarray) -> ReferenceRun:
    """Drive ``controller`` (from a reset) with the periods ``h`` and the inputs ``v``, one step each.

    Parameters
    ----------
    controller : LPVController
        The Python reference (its state is reset first).
    h : ndarray, shape (K,)
        Requested periods (s), as given to the C.
    v : ndarray, shape (K, n_y)
        Controller inputs (references, then measurements), as given to the C.

    Returns
    -------
    ReferenceRun
    """
    controller.reset()
    record = {name: [] for name in ("h", "alpha", "z", "x_next", "updated", "u_raw", "u", "flags")}
    for k in range(len(h)):
        flags = int(controller.set_period(float(h[k])) or 0)
        x = controller.state
        record["h"].append(controller.period)
        record["alpha"].append(controller.polytope.coordinates(controller.period))
        record["z"].append(np.concatenate((x, v[k])))
        record["u_raw"].append(controller.output_unclamped(v[k]))
        record["u"].append(controller.output(v[k]))
        update_flags = int(controller.update(v[k]) or 0)
        record["flags"].append(flags | update_flags)
        record["x_next"].append(controller.state)
        record["updated"].append(not update_flags & (FLAG_Y_NOT_FINITE | FLAG_STATE_OVERFLOW))
    return ReferenceRun(**{name: np.asarray(values) for name, values in record.items()})


def _snap_error(controller: LPVController, h: np.ndarray, u: float, u_h: float) -> np.ndarray:
    """|δh| of the period the C schedules, in single precision.

    Its rounding on the way in, and, where its rounded comparison with an end-tolerance threshold
    may decide otherwise than the reference's, the end tolerance (in double both sides compare the
    same doubles: no error).
    """
    if u_h == 0.0:
        return np.zeros_like(h)
    poly = controller.polytope
    tolerance = period_end_tolerance(poly.h_max, controller.precision)
    thresholds = np.array([poly.h_min - tolerance, poly.h_min + tolerance,
                           poly.h_max - tolerance, poly.h_max + tolerance])
    ambiguous = np.min(np.abs(h[:, None] - thresholds[None, :]), axis=1) <= 8.0 * u * poly.h_max
    return u_h * np.abs(h) + np.where(ambiguous, tolerance + 8.0 * u * poly.h_max, 0.0)


@dataclass(frozen=True)
class CoordinateError:
    """How far computed coordinates α(h) may be from the exact ones, in two parts.

    ``α_computed − α = Σ_j slope[:, :, j] δs_j + ρ`` to first order, with ``|δs_j| ≤ s_error[:, j]``
    (the error of the coordinate's argument s_j, from the period and the literals) and ``|ρ_i| ≤
    rounding[:, i]`` (the rounding of α's own products). The first part moves α along the curve, so
    it changes Θ by ``Σ_j (Σ_i slope_ij T_i) δs_j``: differences of the vertex tables, far smaller than
    the tables where the controller varies little with h.

    Attributes
    ----------
    s_error : ndarray, shape (K, N)
        Bound of |δs_j| (N = 1 for the reduced simplex).
    slope : ndarray, shape (K, r, N)
        ∂α_i/∂s_j.
    rounding : ndarray, shape (K, r)
        Bound of the rounding of α_i from exact s_j.
    """

    s_error: np.ndarray
    slope: np.ndarray
    rounding: np.ndarray


def coordinate_error(controller: LPVController, h: np.ndarray, u: float, u_h: float) -> CoordinateError:
    """The error of coordinates α(h) computed with unit roundoff ``u`` (:class:`CoordinateError`).

    Parameters
    ----------
    controller : LPVController
        Its polytope gives the coordinates' kind and constants.
    h : ndarray, shape (K,)
        Scheduled periods (s).
    u : float
        Unit roundoff of the arithmetic and of the literals.
    u_h : float
        Unit roundoff of the period as passed in (``u`` in single precision, 0 for the reference).

    Returns
    -------
    CoordinateError
    """
    poly = controller.polytope
    r, order, steps = poly.num_vertices, poly.order, len(h)
    if r == 1:
        return CoordinateError(np.zeros((steps, 1)), np.zeros((steps, 1, 1)), np.zeros((steps, 1)))
    dh = _snap_error(controller, h, u, u_h)
    if poly.kind == "grid":
        return _grid_coordinate_error(poly, h, dh, u)
    if poly.kind == "reduced":
        delta_max = poly.h_max - poly.h_min
        s = np.clip((h - poly.h_min) / delta_max, 0.0, 1.0)
        ds = (dh + u * abs(poly.h_min) + u * np.abs(h - poly.h_min)) / delta_max + 3.0 * u * s
        slope = np.empty((steps, r))
        rounding = np.empty((steps, r))
        slope[:, 0], rounding[:, 0] = -1.0, u * (1.0 - s)   # α_1 = 1 − s
        for n in range(2, order + 1):                        # α_n = s^(n-1) − s^n
            slope[:, n - 1] = (n - 1) * s ** (n - 2) - n * s ** (n - 1)
            rounding[:, n - 1] = gamma(n + 1, u) * (s ** (n - 1) + s ** n)
        slope[:, order] = order * s ** (order - 1)          # α_(N+1) = s^N
        rounding[:, order] = gamma(order, u) * s ** order
        return CoordinateError(ds[:, None], slope[:, :, None], rounding)
    lower, upper = poly.power_bounds
    delta = h - poly.h0
    d_delta = dh + u * abs(poly.h0) + u * np.abs(delta)
    bits = (np.arange(r)[:, None] >> np.arange(order)[None, :]) & 1
    s_all, ds_all = [], []
    for j in range(1, order + 1):
        span = float(upper[j - 1] - lower[j - 1])
        power = delta ** j
        if span <= 0.0:  # a zero span: s_j = 0 on both sides
            s_all.append(np.zeros_like(h))
            ds_all.append(np.zeros_like(h))
            continue
        d_power = j * np.abs(delta) ** (j - 1) * d_delta + gamma(j, u) * np.abs(power)
        s = np.clip((power - lower[j - 1]) / span, 0.0, 1.0)
        ds = (d_power + u * abs(float(lower[j - 1])) + u * np.abs(power - lower[j - 1])) / span + 3.0 * u * s
        s_all.append(s)
        ds_all.append(ds)
    s = np.stack(s_all, axis=1)      # (K, N)
    factors = np.where(bits[None, :, :] == 1, s[:, None, :], 1.0 - s[:, None, :])  # (K, r, N)
    slope = np.empty((steps, r, order))
    for j in range(order):
        others = np.prod(np.delete(factors, j, axis=2), axis=2)
        slope[:, :, j] = np.where(bits[None, :, j] == 1, others, -others)
    rounding = gamma(2 * order, u) * np.prod(factors, axis=2)
    return CoordinateError(np.stack(ds_all, axis=1), slope, rounding)


def _grid_coordinate_error(poly, h: np.ndarray, dh: np.ndarray, u: float) -> CoordinateError:
    """:func:`coordinate_error` of the grid's hat functions (``templates/c/{prefix}.c.j2``).

    The C computes ``s = clamp((h − h_min)·(1/δ_max))·M`` (one more rounding than the reduced
    simplex's s, and M times its error), ``i = (int)s`` capped at M − 1 and ``t = s − i`` (exact: s and i
    are within a factor 2), ``α_i = 1 − t`` (one rounding), ``α_(i+1) = t``. The hat functions are
    continuous, so an error of s moves α along the interval of s, or, within that error of a
    breakpoint, along the neighbouring interval: both directions are columns of ``slope`` (their sum
    bounds either).
    """
    steps, r = len(h), poly.num_vertices
    intervals = r - 1
    delta_max = poly.h_max - poly.h_min
    unit = np.clip((h - poly.h_min) / delta_max, 0.0, 1.0)
    d_unit = (dh + u * abs(poly.h_min) + u * np.abs(h - poly.h_min)) / delta_max + 3.0 * u * unit
    scaled = unit * intervals
    d_scaled = intervals * d_unit + u * scaled
    index = np.minimum(scaled.astype(int), intervals - 1)
    t = scaled - index
    rows = np.arange(steps)
    slope = np.zeros((steps, r, 2))
    slope[rows, index, 0], slope[rows, index + 1, 0] = -1.0, 1.0
    below = (t <= d_scaled) & (index >= 1)                      # the interval i − 1 is within reach
    above = (1.0 - t <= d_scaled) & (index + 1 <= intervals - 1)  # the interval i + 1 is
    neighbour = np.where(below, index - 1, np.where(above, index + 1, -1))
    near = neighbour >= 0
    slope[rows[near], neighbour[near], 1] = -1.0
    slope[rows[near], neighbour[near] + 1, 1] = 1.0
    rounding = np.zeros((steps, r))
    rounding[rows, index] = u * (1.0 - t)
    if np.any(near):  # the neighbour's α_k = 1 − t' may be the one rounded
        rounding[rows[near], neighbour[near]] = np.maximum(rounding[rows[near], neighbour[near]], u)
        rounding[rows[near], index[near]] = np.maximum(rounding[rows[near], index[near]], u)
    return CoordinateError(np.stack([d_scaled, d_scaled], axis=1), slope, rounding)


def _summation_weights(terms: int, u: float) -> np.ndarray:
    """γ per term of a left-to-right sum of ``terms`` products (term 1: γ_n; term c ≥ 2: γ_(n−c+2))."""
    weights = np.array([gamma(terms - c + 2, u) for c in range(1, terms + 1)])
    weights[0] = gamma(terms, u)
    return weights


def _blend_error(tables: np.ndarray, alpha: np.ndarray, error: CoordinateError, u: float,
                 u_table: float, eta: float) -> np.ndarray:
    """Bound of |Θ_computed − Θ| for a blend with unit roundoff ``u``.

    The tables are rounded by ``u_table``; ``eta`` per product covers underflow (α's own 2N + 1
    products and the r products α_i T_i).
    """
    magnitude = np.abs(tables)
    r, order = tables.shape[0], error.s_error.shape[1]
    along = np.abs(np.einsum("kij,irc->kjrc", error.slope, tables))  # |∂Θ/∂s_j|
    d_theta = np.einsum("kjrc,kj->krc", along, error.s_error)
    d_theta += np.einsum("ki,irc->krc", error.rounding, magnitude)
    weights = _summation_weights(tables.shape[0], u) + u_table  # vertex 0 first, as lpv_blend sums
    d_theta += np.einsum("ki,irc->krc", np.abs(alpha) * weights[None, :], magnitude)
    d_theta += eta * ((2 * order + 1) * magnitude.sum(axis=0) + r)[None, :, :]
    return d_theta


@dataclass(frozen=True)
class LocalBounds:
    """The per-step local rounding bounds and the controller matrices that propagate them.

    Attributes
    ----------
    output : ndarray, shape (K, n_u)
        c_k: the rounding made in u at step k, the state taken as exact.
    update : ndarray, shape (K, n_x)
        b_k: the rounding made in the state update of step k (0 where the update was skipped).
    A : ndarray, shape (K, n_x, n_x)
        A_K(h_k) (the identity where the update was skipped).
    C : ndarray, shape (K, n_u, n_x)
        C_K(h_k).
    """

    output: np.ndarray
    update: np.ndarray
    A: np.ndarray
    C: np.ndarray


def local_bounds(controller: LPVController, run: ReferenceRun, precision: str) -> LocalBounds:
    """The local rounding bounds of the C in ``precision`` plus those of the double reference.

    Parameters
    ----------
    controller : LPVController
        The reference controller (its vertex tables and polytope).
    run : ReferenceRun
        The reference's run (:func:`reference_run`).
    precision : str
        ``"double"`` or ``"single"``: the C's arithmetic.

    Returns
    -------
    LocalBounds
    """
    nx = controller.nx
    u_c, u_d = UNIT_ROUNDOFF[precision], UNIT_ROUNDOFF["double"]
    u_in = u_c if precision == "single" else 0.0  # h and v rounded to float on the way in
    u_table = u_c if precision == "single" else 0.0
    # (r, nx + nu, m): the reference's layout [[A − I, B], [C, D]]
    tables = np.stack([v.increment_form() for v in controller.vertices])
    m = tables.shape[2]
    eta_c, eta_d = UNDERFLOW[precision], UNDERFLOW["double"]
    c_side = coordinate_error(controller, run.h, u_c, u_in)
    reference_side = coordinate_error(controller, run.h, u_d, 0.0)
    d_theta = (_blend_error(tables, run.alpha, c_side, u_c, u_table, eta_c)
               + _blend_error(tables, run.alpha, reference_side, u_d, 0.0, eta_d))
    theta = np.einsum("ki,irc->krc", run.alpha, tables)
    # the C's products: each row summed left to right over [x; v]; the reference's in BLAS order (γ_m)
    weights = _summation_weights(m, u_c) + gamma(m, u_d)
    product = d_theta + (np.abs(theta) + d_theta) * weights[None, None, :]
    z = np.abs(run.z)
    d_input = np.zeros_like(z)
    d_input[:, nx:] = u_in * z[:, nx:] + (eta_c if precision == "single" else 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        local = np.einsum("krc,kc->kr", product, z) + np.einsum("krc,kc->kr", np.abs(theta), d_input)
        local += m * (eta_c + eta_d)  # each row's m products may underflow
        update = local[:, :nx] + (u_c + u_d) * np.abs(run.x_next) + eta_c + eta_d
    A = np.eye(nx)[None, :, :] + theta[:, :nx, :nx]
    if controller.anti_windup is not None:
        update, A = _anti_windup_terms(controller, run, local[:, nx:], update, A, u_c, u_d, u_table,
                                       eta_c + eta_d)
    update = np.where(run.updated[:, None], update, 0.0)
    A = np.where(run.updated[:, None, None], A, np.eye(nx)[None, :, :])
    return LocalBounds(output=local[:, nx:], update=update, A=A, C=theta[:, nx:, :nx])


def _anti_windup_terms(controller: LPVController, run: ReferenceRun, output: np.ndarray, update: np.ndarray,
                       A: np.ndarray, u_c: float, u_d: float, u_table: float, eta: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The update bound and error map with ``x ← x + E (sat(u) − u)`` (the static anti-windup).

    The excess ``sat(u) − u`` is 1-Lipschitz in u, so the output's local error c_k enters as
    ``|E| c_k``; its subtraction, the products of ``E·excess`` (summed over n_u, then added to x: one
    more rounding of x⁺) and, in single precision, E's rounding to float add to b_k. A state error
    passes the deadzone as ``−E C e`` where u is clamped (slope −1), not at all where it is not: the
    error map is ``A − E S_k C``, S_k the clamped outputs (first order: at a step whose u is within
    rounding of a limit either branch may be taken, by an amount within that rounding).
    """
    E = np.abs(np.asarray(controller.anti_windup, dtype=float))
    nu = E.shape[1]
    excess = np.abs(run.u - run.u_raw)
    products = (gamma(nu + 1, u_c) + gamma(nu + 1, u_d) + u_table) * (excess @ E.T)
    subtraction = (u_c + u_d) * (excess @ E.T)
    with np.errstate(over="ignore", invalid="ignore"):
        update = (update + output @ E.T + products + subtraction + (u_c + u_d) * np.abs(run.x_next)
                  + nu * eta)
    clamped = (run.u != run.u_raw).astype(float)  # (K, n_u)
    C = np.stack([v.C for v in controller.vertices])[0]
    A = A - np.einsum("iu,ku,uc->kic", np.asarray(controller.anti_windup, dtype=float), clamped, C)
    return update, A


def propagate(local: LocalBounds) -> np.ndarray:
    """``β_k = c_k + Σ_{j<k} |C_k A_{k−1} ⋯ A_{j+1}| b_j``: the bound of |δu_k| along the run.

    The row blocks ``W = C_k A_{k−1} ⋯ A_{k−ℓ}`` are carried for every k at once, one lag ℓ per
    iteration (K iterations of a batched product: O(K² n_u n_x²) operations).

    Returns
    -------
    ndarray, shape (K, n_u)
    """
    steps = local.output.shape[0]
    beta = local.output.copy()
    if steps < 2 or local.A.shape[1] == 0:
        return beta
    W = local.C[1:]                   # lag 0: W_k = C_k, for k = 1 .. K−1
    with np.errstate(over="ignore", invalid="ignore"):
        for lag in range(steps - 1):
            # W[i] belongs to k = lag + 1 + i and multiplies b_{k − lag − 1} = b[i]
            beta[lag + 1:] += np.einsum("kuc,kc->ku", np.abs(W), local.update[:steps - 1 - lag])
            if lag + 1 < steps - 1:
                W = np.matmul(W[1:], local.A[1:steps - 1 - lag])
                if not np.any(W):
                    break
    return np.where(np.isnan(beta), np.inf, beta)


def rounding_bound(controller: LPVController, run: ReferenceRun, precision: str) -> np.ndarray:
    """The bound of ``|u_C − u_Python|`` at every step of ``run`` for a C in ``precision``.

    Parameters
    ----------
    controller : LPVController
        The Python reference the run was made with.
    run : ReferenceRun
        :func:`reference_run`'s record of the replay.
    precision : str
        ``"double"`` or ``"single"``.

    Returns
    -------
    ndarray, shape (K, n_u)
        Per step and output, in u's units (first order; see the module docstring).
    """
    return propagate(local_bounds(controller, run, precision))


def one_step_run(controller: LPVController, h: np.ndarray, v: np.ndarray,
                 x_before: np.ndarray) -> ReferenceRun:
    """The reference's single steps from given states: step k from ``x_before[k]``, not from its own state.

    Parameters
    ----------
    controller : LPVController
        The Python reference (reset first; only its period clamping and tables are used).
    h : ndarray, shape (K,)
        Requested periods (s).
    v : ndarray, shape (K, n_y)
        Controller inputs.
    x_before : ndarray, shape (K, n_x)
        The states to step from (the C's, read back after each of its steps).

    Returns
    -------
    ReferenceRun
        ``x_next[k] = x_before[k] + (A − I) x_before[k] + B v_k`` and u from ``x_before[k]``.
    """
    controller.reset()
    nx = controller.nx
    flags, scheduled = [], []
    for period in h:
        flags.append(int(controller.set_period(float(period)) or 0))
        scheduled.append(controller.period)
    flags = np.asarray(flags)
    scheduled = np.asarray(scheduled)
    alpha = np.stack([controller.polytope.coordinates(period) for period in scheduled])
    tables = np.stack([vertex.increment_form() for vertex in controller.vertices])
    theta = np.einsum("ki,irc->krc", alpha, tables)
    finite = np.all(np.isfinite(v), axis=1)
    z = np.concatenate((x_before, np.where(np.isfinite(v), v, 0.0)), axis=1)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging C state: its check fails, no warning
        product = np.einsum("krc,kc->kr", theta, z)
        x_next = np.where(finite[:, None], x_before + product[:, :nx], x_before)
    u_raw = product[:, nx:]
    u = u_raw.copy()
    for i, limits in enumerate(controller.output_limits):
        if limits is not None:
            u[:, i] = np.clip(u[:, i], limits[0], limits[1])
            flags = flags | np.where(u[:, i] != u_raw[:, i], FLAG_U_SATURATED, 0)
    if controller.anti_windup is not None:  # x⁺ += E (sat(u) − u), u = C x of the state before
        with np.errstate(over="ignore", invalid="ignore"):
            x_next = np.where(finite[:, None], x_next + (u - u_raw) @ np.asarray(controller.anti_windup).T,
                              x_next)
    overflow = finite & ~np.all(np.isfinite(x_next), axis=1)
    flags = flags | np.where(~finite, FLAG_Y_NOT_FINITE, 0) | np.where(overflow, FLAG_STATE_OVERFLOW, 0)
    x_next = np.where(overflow[:, None], x_before, x_next)
    return ReferenceRun(h=scheduled, alpha=alpha, z=z, x_next=x_next, updated=finite & ~overflow, u_raw=u_raw,
                        u=u, flags=flags)

