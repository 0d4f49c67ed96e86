"""The size of the synthesis SDP, estimated before cvxpy builds it.

A 30-state plant, a weight with 30 poles or a full box of order 10 made cvxpy and Clarabel run for
many minutes and grow to 8.9 GB. The synthesis SDP of (33)-(35) has, at each of the r vertices, the
two projected LMIs of sizes ``k_R = (n + p_z − m_u) + m_w`` and ``k_S = (n + m_w − p_y) + p_z``, the
coupling of size 2n and two bounds of size n; the variables are R̂, Ŝ (n(n+1)/2 each) and γ.

The peak memory of one solve is modelled by three terms:

* per counted entry: cvxpy's coefficient tensors (every entry of an LMI block depends on every
  entry of R̂ or Ŝ, so a block of size k costs about ``k² · n(n+1)/2`` coefficients) and Clarabel's
  dense scaling block of each PSD cone (``d²`` with ``d = k(k+1)/2``);
* per LMI block: cvxpy's fixed cost of one constraint (it dominates for many small vertices);
* the imported libraries.

The constants are fitted to the peak RSS of single γ solves (pendulum full boxes of 3-256 vertices,
random plants of 12-32 augmented states); ``python benchmarks/sdp_memory.py`` prints estimate and
measurement side by side. A design runs a dozen such solves one after the other, not at once.
"""

import logging
from dataclasses import dataclass

from lpvgen.runtime.errors import InfeasibleError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SdpSize:
    """The estimated size of one synthesis SDP.

    It is computed from the sizes alone, before any solver runs, so that a design whose SDP would
    exceed ``synthesis.max_memory`` is refused (or warned about) before it starts.

    Attributes
    ----------
    vertices : int
        Polytope vertices r.
    states : int
        Augmented plant order n.
    variables : int
        Scalar decision variables.
    lmi_sizes : tuple of int
        Sizes of the PSD blocks (each vertex LMI, coupling, bounds).
    cone_rows : int
        Rows of all PSD cones in vectorised form, Σ k(k+1)/2.
    memory_bytes : float
        Estimated peak memory of building and solving it.
    """

    vertices: int
    states: int
    variables: int
    lmi_sizes: tuple[int, ...]
    cone_rows: int
    memory_bytes: float

    def describe(self) -> str:
        """One phrase for a message."""
        return (f"{self.vertices} vertices, {self.states} states, {self.variables} variables, "
                f"{len(self.lmi_sizes)} LMIs (largest {max(self.lmi_sizes)}), {self.cone_rows} cone rows, "
                f"about {self.memory_bytes / 1e9:.3g} GB")


#: Bytes of peak memory per counted entry (fitted, see module docstring).
BYTES_PER_ENTRY = 40.0
#: Bytes per LMI block (fitted).
BYTES_PER_BLOCK = 0.3e6
#: The process with numpy, scipy, cvxpy and Clarabel imported (bytes, measured).
BASE_BYTES = 150e6


def estimate(vertices: int, n: int, m_w: int, m_u: int, p_z: int, p_y: int) -> SdpSize:
    """Estimate the γ-minimisation SDP of an augmented plant with these dimensions.

    Parameters
    ----------
    vertices : int
        Polytope vertices r.
    n, m_w, m_u, p_z, p_y : int
        Augmented plant order and the sizes of w, u, z, y.

    Returns
    -------
    SdpSize
    """
    k_r = max(n + p_z - m_u, 0) + m_w
    k_s = max(n + m_w - p_y, 0) + p_z
    per_lyapunov = n * (n + 1) // 2
    blocks = [k_r, k_s] * vertices + [2 * n, n, n]
    dependencies = [per_lyapunov] * (2 * vertices) + [2 * per_lyapunov, per_lyapunov, per_lyapunov]
    cone_rows = sum(k * (k + 1) // 2 for k in blocks)
    entries = sum(k * k * dep + (k * (k + 1) // 2) ** 2 for k, dep in zip(blocks, dependencies, strict=True))
    return SdpSize(vertices, n, 2 * per_lyapunov + 1, tuple(blocks), cone_rows,
                   BASE_BYTES + BYTES_PER_ENTRY * entries + BYTES_PER_BLOCK * len(blocks))


def estimate_for(augmented) -> SdpSize:
    """:func:`estimate` for an :class:`~lpvgen.synthesis.augment.AugmentedPlant`."""
    n, m_w, m_u, p_z, p_y = augmented.vertices[0].sizes
    return estimate(len(augmented.vertices), n, m_w, m_u, p_z, p_y)


#: Above this fraction of ``max_memory`` the design proceeds with a warning.
WARNING_FRACTION = 0.5


def check(size: SdpSize, max_memory_gb: float) -> None:
    """Refuse an SDP estimated above ``max_memory_gb``; warn above half of it.

    Raises
    ------
    InfeasibleError
        Exit code 3, one line naming the size and ``synthesis.max_memory``.
    """
    if size.memory_bytes > max_memory_gb * 1e9:
        raise InfeasibleError(
            f"the synthesis SDP is too large for synthesis.max_memory = {max_memory_gb:g} GB "
            f"({size.describe()}); reduce the plant or weight order, use polytope = \"reduced\" or a "
            "lower sampling.taylor_order, or raise synthesis.max_memory")
    if size.memory_bytes > WARNING_FRACTION * max_memory_gb * 1e9:
        log.warning("the synthesis SDP is large (%s; synthesis.max_memory = %g GB): it may take long",
                    size.describe(), max_memory_gb)
