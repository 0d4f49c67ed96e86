"""The discrete polytopic augmented plant P'(H) of eq. 31, one P'_i per vertex (paper §III.B).

Pipeline: the constant weight parts are merged with the continuous plant (eq. 24); the merged plant
is discretised by the Taylor model at each vertex ω_i (eqs. 26-28); the discrete variable input and
output weights (eqs. 29-30) and the strictly proper input filter (Remark 2) are interconnected in
discrete time. States of P' are ``(x, x_I, x_O, x_F)``: plant with constant weight parts, variable
input weights, variable output weights, input filter.

Conventions (documented choices):

* ``u`` is the controller output; the plant is driven by the filtered ``u_p = F u``. The filter
  ``F = ω_F/(s + ω_F)`` has ``ω_F ∝ f``, so its discrete matrices are constant and ``B'_u`` is
  vertex-independent (assumption A2).
* ``D_zu`` acts on ``u`` itself (the commanded input, before the filter). This keeps ``D'_zu`` regular
  and, since ``|F| <= 1``, bounds the plant input too.
"""

from dataclasses import dataclass, replace

import numpy as np

from lpvgen.linear.balancing import diagonally_balanced, two_norm_scaling
from lpvgen.linear.statespace import GeneralizedPlant, StateSpaceMatrices, block_diagonal, block_matrix
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import GeneralProblem, Spec, TrackingProblem
from lpvgen.synthesis.polytope import Polytope
from lpvgen.synthesis.sampling import TaylorModel, zoh
from lpvgen.synthesis.weights import VariableWeight, constant_weight, sensitivity_weight

#: Relative tolerance of the PBH rank test (A3), relative to the matrix norm.
PBH_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class AugmentedPlant:
    """The polytopic discrete augmented plant P'(H) and what built it.

    Attributes
    ----------
    continuous : GeneralizedPlant
        The continuous plant with the constant weight parts merged (eq. 24).
    input_weight, output_weight, input_filter : StateSpaceMatrices
        Discrete, h-independent variable weights (eqs. 29-30) and input filter (Remark 2).
    taylor : TaylorModel
        Taylor model of ``(A, [Bw Bu])`` of the continuous plant.
    polytope : Polytope
        The parameter polytope.
    vertices : tuple of GeneralizedPlant
        P'_i at each vertex ω_i (the grid kind: the exact ZOH plant at each grid period).
    w_names, z_names, y_names, u_names : tuple of str
        Signal names of P'.
    state_blocks : dict
        Sizes of the state partition ``plant, input_weights, output_weights, filter``.
    state_scaling : ndarray
        The states of ``continuous`` are the user's divided by these (``x_user = diag(d) x``, eq. 24's
        plant states; :func:`lpvgen.linear.balancing.two_norm_scaling`): the same in every unit set.
    """

    continuous: GeneralizedPlant
    input_weight: StateSpaceMatrices
    output_weight: StateSpaceMatrices
    input_filter: StateSpaceMatrices
    taylor: TaylorModel
    polytope: Polytope
    vertices: tuple[GeneralizedPlant, ...]
    w_names: tuple[str, ...]
    z_names: tuple[str, ...]
    y_names: tuple[str, ...]
    u_names: tuple[str, ...]
    state_blocks: dict[str, int]
    state_scaling: np.ndarray | None = None

    @property
    def order(self) -> int:
        """Order of P'."""
        return self.vertices[0].A.shape[0]

    def at_parameters(self, H: np.ndarray) -> GeneralizedPlant:
        """P'(H) at any parameter vector H (affine in H)."""
        A_d, B_d = self.taylor.at_parameters(H)
        return self._interconnect(A_d, B_d)

    def taylor_at_period(self, h: float) -> GeneralizedPlant:
        """P'(H(h)): the Taylor model on the curve."""
        A_d, B_d = self.taylor.at_period(h)
        return self._interconnect(A_d, B_d)

    def exact_at_period(self, h: float) -> GeneralizedPlant:
        """The augmented plant with the **exact** ZOH discretisation of the plant at ``h``."""
        B = np.hstack([self.continuous.Bw, self.continuous.Bu])
        A_d, B_d = zoh(self.continuous.A, B, h)
        return self._interconnect(A_d, B_d)

    def interconnect_discrete(self, A_d: np.ndarray, B_d: np.ndarray) -> GeneralizedPlant:
        """P' from a discretised plant ``(A_d, [Bw_d Bu_d])`` (exact ZOH, Taylor, ...)."""
        return self._interconnect(A_d, B_d)

    def _interconnect(self, A_d: np.ndarray, B_d: np.ndarray) -> GeneralizedPlant:
        mw = self.continuous.Bw.shape[1]
        return interconnect(A_d, B_d[:, :mw], B_d[:, mw:], self.continuous, self.input_weight,
                            self.output_weight, self.input_filter)


def interconnect(A: np.ndarray, Bw: np.ndarray, Bu: np.ndarray, plant: GeneralizedPlant,
                 input_weight: StateSpaceMatrices, output_weight: StateSpaceMatrices,
                 input_filter: StateSpaceMatrices) -> GeneralizedPlant:
    """Eq. 31 extended by the input filter: states ``(x, x_I, x_O, x_F)``.

    ``w = C_I x_I + D_I w̃``, ``u_p = C_F x_F`` (``D_F = 0``), ``z̃ = C_O x_O + D_O z``.
    """
    CI, DI, AI, BI = input_weight.C, input_weight.D, input_weight.A, input_weight.B
    CO, DO, AO, BO = output_weight.C, output_weight.D, output_weight.A, output_weight.B
    AF, BF, CF = input_filter.A, input_filter.B, input_filter.C
    if np.any(input_filter.D):
        raise SpecError("problem.input_filter: must be strictly proper (D_F = 0, Remark 2)")
    Cz, Dzw, Dzu = plant.Cz, plant.Dzw, plant.Dzu
    Cy, Dyw, Dyu = plant.Cy, plant.Dyw, plant.Dyu
    n, nI, nO, nF = A.shape[0], AI.shape[0], AO.shape[0], AF.shape[0]
    mu = Bu.shape[1]
    Z = np.zeros
    A_aug = block_matrix([
        [A, Bw @ CI, Z((n, nO)), Bu @ CF],
        [Z((nI, n)), AI, Z((nI, nO)), Z((nI, nF))],
        [BO @ Cz, BO @ Dzw @ CI, AO, Z((nO, nF))],
        [Z((nF, n)), Z((nF, nI)), Z((nF, nO)), AF],
    ])
    Bw_aug = np.vstack([Bw @ DI, BI, BO @ Dzw @ DI, Z((nF, DI.shape[1]))])
    Bu_aug = np.vstack([Z((n, mu)), Z((nI, mu)), BO @ Dzu, BF])
    Cz_aug = np.hstack([DO @ Cz, DO @ Dzw @ CI, CO, Z((CO.shape[0], nF))])
    Cy_aug = np.hstack([Cy, Dyw @ CI, Z((Cy.shape[0], nO)), Dyu @ CF])
    return GeneralizedPlant(
        A=A_aug, Bw=Bw_aug, Bu=Bu_aug, Cz=Cz_aug, Dzw=DO @ Dzw @ DI, Dzu=DO @ Dzu,
        Cy=Cy_aug, Dyw=Dyw @ DI, Dyu=Z((Cy.shape[0], mu)),
    )


def input_filter(bandwidth: float, h_min: float, num_inputs: int) -> StateSpaceMatrices:
    """Discrete first-order filter ``ω_F/(s + ω_F)`` per input, ``ω_F = bandwidth·h_min·f``.

    Parameters
    ----------
    bandwidth : float
        ω_F at h = h_min (rad/s).
    h_min : float
        Smallest period (s).
    num_inputs : int
        Number of control inputs.

    Returns
    -------
    StateSpaceMatrices
        ``A = e^{−bw·h_min} I``, ``B = (1 − e^{−bw·h_min}) I``, ``C = I``, ``D = 0``: constant in h.
    """
    a = bandwidth * h_min
    A_d, B_d = zoh(np.array([[-a]]), np.array([[a]]), 1.0)
    eye = np.eye(num_inputs)
    return StateSpaceMatrices(A_d[0, 0] * eye, B_d[0, 0] * eye, eye.copy(), np.zeros((num_inputs,) * 2))


def _discrete_variable(weights: list[VariableWeight]) -> StateSpaceMatrices:
    return block_diagonal(*[w.discrete() for w in weights])


def tracking_plant(spec: Spec) -> tuple[GeneralizedPlant, StateSpaceMatrices, StateSpaceMatrices, dict]:
    """The tracking problem of Fig. 4 / eq. 43 as a merged continuous plant and discrete weights.

    ``w = [r; d_u]``, ``z = [e; u]`` (weighted by ``W_e`` and ``W_u = 1/M_U``), ``e = r − M x``,
    controller input ``[r; y]``.
    """
    problem = spec.problem
    assert isinstance(problem, TrackingProblem)
    A, B, C, D = spec.plant.A, spec.plant.B, spec.plant.C, spec.plant.D
    n, m, p, k = A.shape[0], B.shape[1], C.shape[0], problem.tracked.shape[0]
    M = problem.tracked
    Z, eye = np.zeros, np.eye
    md = m if problem.input_disturbance else 0
    Bw = np.hstack([Z((n, k)), B[:, :md] if md else Z((n, 0))])
    Cz = np.vstack([-M, Z((m, n))])
    Dzw = np.block([[eye(k), Z((k, md))], [Z((m, k)), Z((m, md))]])
    Dzu = np.vstack([Z((k, m)), eye(m) / problem.M_U])
    Cy = np.vstack([Z((k, n)), C])
    Dyw = np.block([[eye(k), Z((k, md))], [Z((p, k)), D if md else Z((p, 0))]])
    Dyu = np.vstack([Z((k, m)), D])
    plant = GeneralizedPlant(A, Bw, B, Cz, Dzw, Dzu, Cy, Dyw, Dyu)
    h_min = spec.sampling.h_min
    errors = [sensitivity_weight(h_min, w.M_S, w.eps_S, w.w_S_max,
                                 "weights.error" if len(set(problem.error_weights)) == 1
                                 else f"weights.error[{i}]")
              for i, w in enumerate(problem.error_weights)]
    output_weight = _discrete_variable(errors + [VariableWeight(1.0)] * m)
    input_weight = StateSpaceMatrices.gain(eye(k + md))
    names = {
        "w": tuple(f"r{i}" for i in range(k)) + tuple(f"d_u{i}" for i in range(md)),
        "z": tuple(f"W_e*e{i}" for i in range(k)) + tuple(f"W_u*u{i}" for i in range(m)),
        "y": tuple(f"r{i}" for i in range(k)) + tuple(f"y{i}" for i in range(p)),
        "u": tuple(f"u{i}" for i in range(m)),
    }
    return plant, input_weight, output_weight, names


def general_plant(spec: Spec) -> tuple[GeneralizedPlant, StateSpaceMatrices, StateSpaceMatrices, dict]:
    """The general problem of Fig. 2: constant weight parts merged (eq. 24), variable parts discrete."""
    problem = spec.problem
    assert isinstance(problem, GeneralProblem)
    P = problem.plant
    h_min = spec.sampling.h_min
    const_in = block_diagonal(*[constant_weight(w.constant_num, w.constant_den, w.field)
                                for w in problem.input_weights])
    const_out_parts = [constant_weight(w.constant_num, w.constant_den, w.field)
                       for w in problem.output_weights]
    for i, part in enumerate(const_out_parts):
        if part.order > 0 and np.any(P.Dzu[i]):
            raise SpecError(
                f"weights.output[{i}]: a dynamic constant part on a channel that sees u (plant.Dzu row "
                f"{i} is non-zero) would make B'_u depend on h (A2); make it static or put its "
                "dynamics in the variable part"
            )
    const_out = block_diagonal(*const_out_parts)
    n, nIc, nOc = P.A.shape[0], const_in.order, const_out.order
    mw, mu = P.Bw.shape[1], P.Bu.shape[1]
    Z = np.zeros
    # Merge: w' -> W_Ic -> P -> z -> W_Oc. States (x, x_Ic, x_Oc).
    A = np.block([
        [P.A, P.Bw @ const_in.C, Z((n, nOc))],
        [Z((nIc, n)), const_in.A, Z((nIc, nOc))],
        [const_out.B @ P.Cz, const_out.B @ P.Dzw @ const_in.C, const_out.A],
    ])
    Bw = np.vstack([P.Bw @ const_in.D, const_in.B, const_out.B @ P.Dzw @ const_in.D])
    Bu = np.vstack([P.Bu, Z((nIc, mu)), Z((nOc, mu))])
    Cz = np.hstack([const_out.D @ P.Cz, const_out.D @ P.Dzw @ const_in.C, const_out.C])
    Dzw = const_out.D @ P.Dzw @ const_in.D
    Dzu = const_out.D @ P.Dzu
    Cy = np.hstack([P.Cy, P.Dyw @ const_in.C, Z((P.Cy.shape[0], nOc))])
    Dyw = P.Dyw @ const_in.D
    merged = GeneralizedPlant(A, Bw, Bu, Cz, Dzw, Dzu, Cy, Dyw, P.Dyu)
    variable_in = [VariableWeight.from_rad_per_s(h_min, w.gain, list(w.zeros), list(w.poles),
                                                 list(w.zero_offsets), list(w.pole_offsets), w.field)
                   for w in problem.input_weights]
    variable_out = [VariableWeight.from_rad_per_s(h_min, w.gain, list(w.zeros), list(w.poles),
                                                  list(w.zero_offsets), list(w.pole_offsets), w.field)
                    for w in problem.output_weights]
    names = {"w": tuple(f"w{i}" for i in range(mw)), "z": tuple(f"z{i}" for i in range(P.Cz.shape[0])),
             "y": tuple(f"y{i}" for i in range(P.Cy.shape[0])), "u": tuple(f"u{i}" for i in range(mu))}
    return merged, _discrete_variable(variable_in), _discrete_variable(variable_out), names


def build_augmented_plant(spec: Spec) -> AugmentedPlant:
    """Build P'_i at every vertex for the spec's problem, and check A1-A3.

    Parameters
    ----------
    spec : Spec
        A validated specification.

    Returns
    -------
    AugmentedPlant
    """
    builder = tracking_plant if spec.kind == "tracking" else general_plant
    plant, input_weight, output_weight, names = builder(spec)
    plant, scaling = unit_free(plant)
    sampling = spec.sampling
    if sampling.polytope == "auto":
        raise ValueError("polytope = \"auto\" is resolved by the design pipeline: build the augmented plant "
                         "of \"reduced\" or \"grid\"")
    polytope = Polytope.build(sampling.polytope, sampling.taylor_order, sampling.h_min, sampling.h_max,
                              sampling.expansion_point, sampling.grid_periods)
    taylor = TaylorModel.build(plant.A, np.hstack([plant.Bw, plant.Bu]), polytope.h0, polytope.order)
    filt = input_filter(spec.problem.filter_bandwidth, sampling.h_min, plant.Bu.shape[1])
    partial = AugmentedPlant(plant, input_weight, output_weight, filt, taylor, polytope, (), names["w"],
                             names["z"], names["y"], names["u"],
                             {"plant": plant.A.shape[0], "input_weights": input_weight.order,
                              "output_weights": output_weight.order, "filter": filt.order}, scaling)
    if polytope.kind == "grid" and polytope.num_vertices > 1:  # the exact ZOH plant at each grid period
        vertices = tuple(partial.exact_at_period(float(h)) for h in polytope.periods)
    else:
        vertices = tuple(partial.at_parameters(omega) for omega in polytope.vertices)
    augmented = AugmentedPlant(**{**partial.__dict__, "vertices": vertices})
    check_assumptions(augmented.vertices)
    return augmented


def unit_free(plant: GeneralizedPlant) -> tuple[GeneralizedPlant, np.ndarray]:
    """The continuous plant in states that do not depend on the user's units, and their scaling d.

    ``x_user = diag(d) x`` with d from :func:`lpvgen.linear.balancing.two_norm_scaling` of
    ``[[A, Bw Bu], [Cz; Cy, 0]]``: a change of state units moves d and nothing else, so the
    discretisation, the LMIs, the reconstruction and the certificate see the same matrices (to
    rounding) in every unit set. Without it, the exact ZOH of a plant with states in 10⁻⁶ beside 10⁶
    lost the small entries (a stabilisable plant failed A3) and γ_certified moved by 2.6×.
    """
    d = two_norm_scaling(plant.A, np.hstack([plant.Bw, plant.Bu]), np.vstack([plant.Cz, plant.Cy]))
    scaled = replace(plant, A=plant.A * d[None, :] / d[:, None], Bw=plant.Bw / d[:, None],
                     Bu=plant.Bu / d[:, None], Cz=plant.Cz * d[None, :], Cy=plant.Cy * d[None, :])
    return scaled, d


def _uncontrollable_modes(A: np.ndarray, B: np.ndarray) -> list[complex]:
    """Eigenvalues λ with |λ| >= 1 at which ``[A − λI, B]`` loses rank (PBH test)."""
    n = A.shape[0]
    bad = []
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), 1.0)
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-12:
            continue
        singular = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        if singular[-1] <= PBH_TOLERANCE * scale:
            bad.append(complex(lam))
    return bad


def check_assumptions(vertices: tuple[GeneralizedPlant, ...]) -> None:
    """Check A1-A3 of §IV at every vertex; raise :class:`SpecError` naming matrix and vertex.

    A1: ``D'_yu = 0``. A2: ``B'_u, C'_y, D'_zu, D'_yw`` identical (bit for bit) at every vertex.
    A3: ``(A'_i, B'_u)`` stabilisable and ``(A'_i, C'_y)`` detectable at each vertex (PBH test; the
    quadratic versions are checked by the LMI feasibility itself).
    """
    first = vertices[0]
    for i, vertex in enumerate(vertices):
        for name in ("A", "Bw", "Bu", "Cz", "Cy", "Dzw", "Dzu", "Dyw", "Dyu"):
            if not np.all(np.isfinite(getattr(vertex, name))):
                # before this check the NaN made "B'_u differs between vertex 0 and vertex 0"
                raise SpecError(f"the augmented plant overflows: {name}' has NaN or inf entries at vertex "
                                f"{i}; lower the weight frequencies, problem.input_filter.bandwidth or "
                                "sampling.h_max (docs/spec.md, Ranges)")
        if np.any(vertex.Dyu != 0):
            raise SpecError(f"A1 violated: D'_yu is non-zero at vertex {i}; the controller input must not "
                            "depend directly on u")
        for name in ("Bu", "Cy", "Dzu", "Dyw"):
            if not np.array_equal(getattr(vertex, name), getattr(first, name)):
                raise SpecError(f"A2 violated: {_PRIMED[name]} differs between vertex 0 and vertex {i}; it "
                                "must be parameter-independent (add the strictly proper input filter)")
    for i, vertex in enumerate(vertices):
        A, Bu, Cy = diagonally_balanced(vertex.A, vertex.Bu, vertex.Cy)
        bad = _uncontrollable_modes(A, Bu)
        if bad:
            raise SpecError(f"A3 violated: (A'_{i}, B'_u) is not stabilisable at vertex {i}: mode(s) "
                            f"{_fmt(bad)} are unstable and uncontrollable; the plant cannot be stabilised")
        bad = _uncontrollable_modes(A.T, Cy.T)
        if bad:
            raise SpecError(f"A3 violated: (A'_{i}, C'_y) is not detectable at vertex {i}: mode(s) "
                            f"{_fmt(bad)} are unstable and unobservable; measure more outputs")


_PRIMED = {"Bu": "B'_u", "Cy": "C'_y", "Dzu": "D'_zu", "Dyw": "D'_yw"}


def _fmt(values: list[complex]) -> str:
    return ", ".join(f"{v.real:.6g}" + (f"{v.imag:+.3g}j" if v.imag else "") for v in values)
