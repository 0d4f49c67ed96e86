"""The proof of the emitted controller: ``verify`` and ``emit`` run it on the vertex matrices of the C.

A design.json holds the synthesis controllers K_i (what the design-time certificate proved) and the
emitted controller (K followed by the input filter, in balanced coordinates: what the C tables hold).
Its integrity hash guards against accidents only: anyone can edit a field and recompute it. So the
emitted vertices are proved themselves, on the exact sampled plant under arbitrary switching of h,
by the construction of :mod:`lpvgen.certificate.quantised_certificate` (the emitted controller as a map
``y ↦ u`` into the augmented plant, restricted to the subspace where its copy of the filter agrees
with the plant's). The γ that ``emit`` writes into the header and that ``verify`` prints is the γ of
that proof, never a stored field. Before the proof, the emitted vertices must be the ones rebuilt
from the synthesis controllers (to rounding), and after it the stored ``γ_certified`` must agree with
the proof: a file that disagrees with itself is refused (exit 3), whatever its hash says.
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.runtime.errors import NotCertifiedError

#: Two proofs of one loop in two coordinate systems agree to twice the proof's resolution (the γ a
#: proof fixes is ``(1 + rtol)`` times the largest γ a cell centre needs, rtol = 1e-4): the stored
#: γ_certified (proved on the synthesis controllers) and the emitted controller's γ.
GAMMA_AGREEMENT = 2e-4


@dataclass(frozen=True)
class EmittedProof:
    """The exact-plant proof of the emitted vertex matrices.

    Attributes
    ----------
    gamma : float
        γ proved for the exact sampled plant with exactly the emitted vertices, under arbitrary
        switching of h in [h_min, h_max], with the controller given the interval ahead of each sample;
        with ``sampling.schedule = "behind"``, ``{prefix}_step_behind`` runs this same loop. The
        header's ``gamma_certified``.
    frozen_gamma : float
        The largest frozen-period H∞ norm of that loop on a grid of h (slycot ab13dd): a lower bound
        of ``gamma``, checked against it.
    stored_gamma : float
        The design file's ``gamma.certified``, which agrees with ``gamma`` to :data:`GAMMA_AGREEMENT`.
    lyapunov : str
        ``"stored"`` (the design file's matrix proved it) or ``"fresh"`` (a fresh matrix from an SDP).
    seconds : float
        Wall time of the proof.
    """

    gamma: float
    frozen_gamma: float
    stored_gamma: float
    lyapunov: str
    seconds: float


def prove_emitted(design, origin: str | None = None) -> EmittedProof:
    """Prove the emitted controller of ``design`` and check the file's claims against the proof.

    Parameters
    ----------
    design : Design
        The design whose ``controller`` vertices are (or will be) rendered.
    origin : str, optional
        The file's name, for the messages (default: the design's name).

    Returns
    -------
    EmittedProof

    Raises
    ------
    NotCertifiedError
        The emitted vertices are not the ones rebuilt from the synthesis controllers, they have no
        certificate on the exact plant, or the stored γ_certified disagrees with their proof.
    """
    import time

    from lpvgen.certificate.quantised_certificate import quantised_certificate

    where = origin or design.name
    start = time.perf_counter()
    try:
        result = quantised_certificate(design, design.controller.vertices, tolerance=GAMMA_AGREEMENT)
    except ValueError as error:  # the emitted structure (D = 0, one output map C) is not the filter's
        raise NotCertifiedError(f"{where}: controller: {_reason(error)}; the file was edited: re-run "
                                "`lpvgen design`") from None
    # the proof is of the loop with the controller at the interval ahead of each sample; with
    # sampling.schedule = "behind" the C's step_behind runs that same loop (the update of each sample a
    # sample late, over the measured interval), which needs u = C x with one C: the quantised
    # certificate above refuses any other output map
    stored = float(design.gamma.certified)
    field = "gamma.certified"
    if not np.isfinite(result.gamma):
        raise NotCertifiedError(f"{where}: controller: the emitted vertex matrices have no common quadratic "
                                "certificate on the exact sampled plant; re-run `lpvgen design`")
    if not abs(result.gamma - stored) <= GAMMA_AGREEMENT * stored:
        raise NotCertifiedError(f"{where}: {field}: the file claims {stored:.9g}, the proof of the "
                                f"emitted controller gives {result.gamma:.9g}; re-run `lpvgen design`")
    lyapunov = "fresh" if result.exact.fresh_lyapunov is not None else "stored"
    return EmittedProof(float(result.gamma), float(result.frozen_gamma), stored, lyapunov,
                        time.perf_counter() - start)


def _reason(error: ValueError) -> str:
    """The message of a structure error without its ``quantised certificate:`` prefix."""
    return str(error).removeprefix("quantised certificate: ")
