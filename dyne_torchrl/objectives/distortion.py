"""Riemannian geometry of a map's Jacobian, for isometric regularization (seed eq. 11-13).

Small pure functions of tensors. A map ``f: X -> Y`` between flat spaces of dimensions
``n_in`` and ``n_out`` is described at a batch of ``N`` points by its Jacobians ``J`` of shape
``(N, n_out, n_in)``. With a metric ``G`` on X and ``H`` on Y (identity in the paper) the seed
penalizes the eigenvalues ``lambda_i`` of ``M = J^T H(f(x)) J G^-1``.

For a wide map (``n_in > n_out``, the action encoder mean of eq. 8: 8 -> 2) that ``n_in x n_in``
matrix has at least ``n_in - n_out`` zero eigenvalues whatever the map is (six of eight for the
encoder), so ``log 0`` is undefined and eq. 11 adds a constant. Its nonzero spectrum is that of
the ``n_out x n_out`` matrix ``J G^-1 J^T H``, which is what is regularized for wide maps: its
eigenvalues are all one exactly when ``f`` is a co-isometry (rows of ``J`` orthonormal for
identity metrics). Everywhere below ``n = min(n_in, n_out)`` and ``M`` is ``n x n``.

Metrics are ``None`` (identity), a constant SPD matrix ``(d, d)`` or one per point
``(N, d, d)``. The Jacobians themselves come from :mod:`dyne_torchrl.objectives.jacobian`.
"""

from __future__ import annotations

import torch
from torch import Tensor


def whitened_jacobian(
    J: Tensor, metric_in: Tensor | None = None, metric_out: Tensor | None = None
) -> Tensor:
    """``L_H^T J L_G^-T`` with Cholesky factors ``H = L_H L_H^T`` and ``G = L_G L_G^T``.

    Its Gram matrices carry the spectrum of eq. 11-13: ``Jw^T Jw = L_G^-1 J^T H J L_G^-T`` is
    similar to ``J^T H J G^-1`` and ``Jw Jw^T = L_H^T J G^-1 J^T L_H`` to ``J G^-1 J^T H``,
    and both are symmetric whatever ``G`` and ``H`` are (``J^T H J G^-1`` itself is not, unless
    ``G`` commutes with it). With identity metrics it is ``J`` itself.

    Args:
        J: Jacobians, ``(N, n_out, n_in)``.
        metric_in: ``G`` on the input space, ``(n_in, n_in)`` or ``(N, n_in, n_in)``.
        metric_out: ``H`` on the output space at ``f(x)``, ``(n_out, n_out)`` or
            ``(N, n_out, n_out)``.
    """
    if metric_out is not None:
        J = torch.linalg.cholesky(metric_out).mT @ J
    if metric_in is not None:
        # X L_G^T = J, with L_G^T upper triangular.
        J = torch.linalg.solve_triangular(
            torch.linalg.cholesky(metric_in).mT, J, upper=True, left=False
        )
    return J


def pullback_matrix(
    J: Tensor, metric_in: Tensor | None = None, metric_out: Tensor | None = None
) -> Tensor:
    """The ``n x n`` matrix of eq. 11-13, ``n = min(n_in, n_out)``, in symmetric form.

    Similar to ``M = J^T H J G^-1`` for a tall map (``n_in <= n_out``, the action decoder of
    eq. 10) and to ``J G^-1 J^T H`` for a wide one (the encoder mean of eq. 8); see
    :func:`whitened_jacobian`. Returns ``(N, n, n)``, symmetric positive semi-definite.
    """
    Jw = whitened_jacobian(J, metric_in, metric_out)
    return Jw.mT @ Jw if J.shape[-1] <= J.shape[-2] else Jw @ Jw.mT


def pullback_eigenvalues(
    J: Tensor, metric_in: Tensor | None = None, metric_out: Tensor | None = None
) -> Tensor:
    """Eigenvalues ``lambda`` of :func:`pullback_matrix`, ``(N, n)``, in descending order.

    Computed as the squared singular values of :func:`whitened_jacobian` rather than by an
    eigensolver on ``M``: forming ``M`` squares the condition number, so in float32 the small
    eigenvalues of a nearly rank-deficient ``J`` drown in rounding (and can come out negative),
    while ``svdvals`` resolves them. Its gradient stays finite at repeated eigenvalues
    (``M = c I``), where an eigenvector-based formula would divide by their gap.
    """
    return torch.linalg.svdvals(whitened_jacobian(J, metric_in, metric_out)).square()


def _trace(M: Tensor) -> Tensor:
    return M.diagonal(dim1=-2, dim2=-1).sum(-1)


def _trace_of_square(M: Tensor) -> Tensor:
    # Tr(M M) = sum_ij M_ij M_ji = sum_i lambda_i^2 for any square M, symmetric or not.
    return (M * M.mT).sum((-2, -1))


def iso_distortion(M: Tensor) -> Tensor:
    """Eq. 11, ``sum_i (lambda_i - 1)^2`` per point, as ``Tr(M^2) - 2 Tr(M) + n``.

    Polynomial in the eigenvalues, so no eigensolver is needed. ``M`` is ``(N, n, n)``, any
    matrix similar to the pullback (:func:`pullback_matrix` or ``J^T H J G^-1`` itself).
    """
    return _trace_of_square(M) - 2.0 * _trace(M) + M.shape[-1]


def iso_harmonic_distortion(M: Tensor) -> Tensor:
    """Eq. 13, ``Tr M`` per point (``||J||_F^2`` for identity metrics).

    On its own it is minimized by a constant map: a smoothness penalty that only the other
    terms of the objective keep from collapsing the map.
    """
    return _trace(M)


def relaxed_distortion(M: Tensor) -> Tensor:
    """IRVAE's relaxed distortion (Lee et al., ICLR 2022), ``E[Tr M^2] / E[Tr M]^2``.

    A scalar for the whole batch: expectations run over the points. Invariant to scaling
    the map, it reaches its minimum ``1/n`` when ``M = c I`` with the same ``c`` at every
    point (a scaled isometry, by Cauchy-Schwarz). IRVAE estimates both traces with random
    projections; here they are exact. A batch where the map is constant (``M = 0``, a 0/0)
    gives 0 rather than NaN.
    """
    mean_trace = _trace(M).mean()
    return _trace_of_square(M).mean() / mean_trace.square().clamp_min(torch.finfo(M.dtype).tiny)


def iso_log_distortion(eigenvalues: Tensor, relative_floor: float = 0.0) -> Tensor:
    """Eq. 12, ``sum_i log^2 lambda_i`` per point, from :func:`pullback_eigenvalues`.

    Eq. 12 is infinite where ``J`` loses rank (``lambda -> 0``), and its gradient in a singular
    value ``sigma`` of ``J`` is ``4 log(sigma^2) / sigma``, which blows up near rank deficiency
    (a rank-1 decoder Jacobian gave a gradient norm of about 1e3 at ``nu = 1e-4``). Each
    eigenvalue is therefore shifted, ``log(lambda_i + f)``, by a floor
    ``f = relative_floor * mean_i lambda_i + eps^2`` (the mean detached, ``eps`` the dtype's
    machine epsilon): the relative part scales with the map itself, so a collapsed direction
    of a map of any size gets a gradient bounded by about ``2 |log f| / sqrt(f)`` and is still
    pushed back up; the ``eps^2`` part keeps ``J = 0`` finite and is about the smallest
    eigenvalue the singular values of a unit-scale ``J`` resolve. A floor moves the value by
    ``O(f / lambda)`` where ``lambda >> f``. ``relative_floor = 0`` is eq. 12 as written (up to
    ``eps^2``), the value the diagnostics report; the loss uses
    :data:`LOG_RELATIVE_FLOOR`.
    """
    floor = torch.finfo(eigenvalues.dtype).eps ** 2
    if relative_floor:
        floor = floor + relative_floor * eigenvalues.detach().mean(-1, keepdim=True)
    return torch.log(eigenvalues + floor).square().sum(-1)


#: The relative floor of iso-log's training loss (:func:`iso_log_distortion`): an eigenvalue a
#: thousand times below the map's mean is treated as that small, no smaller.
LOG_RELATIVE_FLOOR = 1e-3


def condition_number(eigenvalues: Tensor, resolution: float | None = None) -> Tensor:
    """``lambda_max / lambda_min`` per point, in the eigenvalues' dtype.

    ``lambda_min`` is floored at ``lambda_max * resolution`` (default ``eps^2`` of the dtype),
    below which the singular values of ``J`` do not resolve it, so a rank-deficient point reads
    ``1 / resolution`` (about 7e13 for a float32 ``J``) rather than overflowing to inf; ``J =
    0`` (every eigenvalue 0, no direction at all) reads the same, never 0.
    """
    if resolution is None:
        resolution = torch.finfo(eigenvalues.dtype).eps ** 2
    largest = eigenvalues.amax(-1)
    smallest = torch.maximum(eigenvalues.amin(-1), largest * resolution)
    degenerate = largest <= 0
    ratio = largest / torch.where(degenerate, torch.ones_like(smallest), smallest)
    return torch.where(degenerate, torch.full_like(largest, 1 / resolution), ratio)


def log_det(eigenvalues: Tensor) -> Tensor:
    """``log det M = sum_i log lambda_i`` per point, floored away from ``log 0``."""
    return eigenvalues.clamp_min(torch.finfo(eigenvalues.dtype).tiny).log().sum(-1)


#: The distortions :func:`geometry_summary` reports, by kind (eq. 11, 12, 13).
SUMMARY_KINDS = ("iso", "log", "harmonic")


@torch.no_grad()
def geometry_summary(
    J: Tensor, metric_in: Tensor | None = None, metric_out: Tensor | None = None
) -> dict[str, float]:
    """How far a map is from an isometry at a sample of points: what a trained map records.

    Returns the means over the points of the iso, iso-log and iso-harmonic distortions (eq.
    11-13, iso-log without the training floor) and the median and 90th percentile of the
    condition number ``lambda_max / lambda_min``; the mean of a ratio that a few near-singular
    points can make huge says little. Computed in float64 from the Jacobians (the eigenvalues
    of a float32 ``J``, squared singular values, are exact to its precision), while the
    condition number's floor is the one of ``J``'s own dtype (see :func:`condition_number`).

    Args:
        J: Jacobians, ``(N, n_out, n_in)``.
        metric_in, metric_out: as for :func:`pullback_matrix`.
    """
    dtype = J.dtype
    J = J.double()
    metric_in = None if metric_in is None else metric_in.double()
    metric_out = None if metric_out is None else metric_out.double()
    M = pullback_matrix(J, metric_in, metric_out)
    eigenvalues = pullback_eigenvalues(J, metric_in, metric_out)
    cond = condition_number(eigenvalues, resolution=torch.finfo(dtype).eps ** 2)
    quantiles = torch.quantile(cond, torch.tensor([0.5, 0.9], dtype=cond.dtype))
    return {
        "iso": float(iso_distortion(M).mean()),
        "log": float(iso_log_distortion(eigenvalues).mean()),
        "harmonic": float(iso_harmonic_distortion(M).mean()),
        "cond_median": float(quantiles[0]),
        "cond_p90": float(quantiles[1]),
    }
