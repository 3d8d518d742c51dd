"""Monte Carlo estimator helpers, in pure Dr.Jit: the multiple-importance
weight, the path-replay gradient factor and the non-finite guard that every
integrator of the project (and the bench's references) combine samples with.

Papers:
- Veach 1997, "Robust Monte Carlo Methods for Light Transport Simulation",
  Eq. 9.13 (the power heuristic).
- Vicini, Speierer & Jakob 2021, "Path Replay Backpropagation", Sec. 4 and
  Eq. 10 (detached MIS weights; the relative gradient factor).
"""
import drjit as dr

from .bounds import finite  # noqa: F401 (the non-finite guard: x where finite, else 0)


def mis_weight_power(pdf_a, pdf_b):
    """Power-heuristic MIS weight of strategy a, detached.

    Ref: Veach 1997, Eq. 9.13 with beta = 2:  w_a = p_a^2 / (p_a^2 + p_b^2).

    ``pdf_a``, ``pdf_b``: densities in the same measure (solid angle), >= 0.
    Returns 1 where ``pdf_b`` = 0 < ``pdf_a``, and 0 where both are 0 or a
    density is infinite (the ratio is then not finite: 0/0 or inf/inf).
    The weight is detached: it is a partition of unity over strategies, so
    its derivative is not part of the estimator (Vicini et al. 2021, Sec. 4).
    """
    a2 = dr.square(dr.detach(pdf_a))
    b2 = dr.square(dr.detach(pdf_b))
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def relative_grad(x):
    """A factor of primal value 1 whose derivative is dx / x.

    Multiplying a detached radiance L = f * (rest) by ``relative_grad(f)``
    injects the derivative L * df / f = (rest) * df without re-evaluating
    the rest of the path (Vicini et al. 2021, Eq. 10).  The input is guarded
    before it is inverted: where x = 0 the factor's derivative is 0, never
    0 * inf (a NaN that would reach the parameter's gradient).
    """
    xd = dr.detach(x)
    inv = dr.select(xd != 0, dr.rcp(dr.select(xd != 0, xd, 1.0)), 0.0)
    scaled = x * inv
    return scaled - dr.detach(scaled) + 1.0
