"""Closed forms and references for the geometry of isometric regularization (eq. 11-13)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn
from torchrl.modules import MLP

from dyne_torchrl.objectives.distortion import (
    condition_number,
    geometry_summary,
    iso_distortion,
    iso_harmonic_distortion,
    iso_log_distortion,
    log_det,
    pullback_eigenvalues,
    pullback_matrix,
    relaxed_distortion,
)
from dyne_torchrl.objectives.jacobian import jacobian, linear_stack, linear_stack_jacobian

F64 = torch.float64


def orthonormal(rows: int, cols: int, batch: int = 5, dtype=F64) -> torch.Tensor:
    """A batch of matrices with orthonormal columns (tall) or rows (wide)."""
    q = torch.linalg.qr(torch.randn(batch, max(rows, cols), min(rows, cols), dtype=dtype)).Q
    return q if rows >= cols else q.mT


def random_spd(dim: int, *batch: int) -> torch.Tensor:
    a = torch.randn(*batch, dim, dim, dtype=F64)
    return a @ a.mT + dim * torch.eye(dim, dtype=F64)


def distortions(J: torch.Tensor, metric_in=None, metric_out=None) -> dict[str, torch.Tensor]:
    M = pullback_matrix(J, metric_in, metric_out)
    return {
        "iso": iso_distortion(M),
        "log": iso_log_distortion(pullback_eigenvalues(J, metric_in, metric_out)),
        "harmonic": iso_harmonic_distortion(M),
        "relaxed": relaxed_distortion(M),
    }


def reference_distortions(J: torch.Tensor) -> dict[str, torch.Tensor]:
    """The same quantities from an eigensolver on the n x n Gram matrix (identity metrics)."""
    gram = J.mT @ J if J.shape[-1] <= J.shape[-2] else J @ J.mT
    lam = torch.linalg.eigvalsh(gram)
    return {
        "iso": ((lam - 1) ** 2).sum(-1),
        "log": torch.log(lam).square().sum(-1),
        "harmonic": lam.sum(-1),
        "relaxed": lam.square().sum(-1).mean() / lam.sum(-1).mean().square(),
    }


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.mark.parametrize("shape", [(8, 2), (2, 8), (3, 3)], ids=["tall", "wide", "square"])
@pytest.mark.parametrize("scale", [1.0, 0.5, 3.0])
def test_scaled_isometry_closed_forms(shape, scale):
    J = scale * orthonormal(*shape)
    n = min(shape)
    values = distortions(J)
    torch.testing.assert_close(values["iso"], torch.full((5,), n * (scale**2 - 1) ** 2, dtype=F64))
    expected_log = n * math.log(scale**2) ** 2
    torch.testing.assert_close(values["log"], torch.full((5,), expected_log, dtype=F64))
    torch.testing.assert_close(values["harmonic"], torch.full((5,), n * scale**2, dtype=F64))
    # Scale-invariant, minimal (1/n) at a scaled isometry.
    torch.testing.assert_close(values["relaxed"], torch.tensor(1 / n, dtype=F64))
    lam = pullback_eigenvalues(J)
    assert lam.shape == (5, n)
    torch.testing.assert_close(condition_number(lam), torch.ones(5, dtype=F64))
    torch.testing.assert_close(log_det(lam), torch.full((5,), n * math.log(scale**2), dtype=F64))


@pytest.mark.parametrize("shape", [(8, 2), (2, 8)], ids=["tall", "wide"])
def test_values_and_gradients_match_eigvalsh_reference(shape):
    J = torch.randn(6, *shape, dtype=F64, requires_grad=True)
    ours, reference = distortions(J), reference_distortions(J)
    for kind in ours:
        torch.testing.assert_close(ours[kind], reference[kind])
        (grad,) = torch.autograd.grad(ours[kind].sum(), J, retain_graph=True)
        (grad_ref,) = torch.autograd.grad(reference[kind].sum(), J, retain_graph=True)
        torch.testing.assert_close(grad, grad_ref)


@pytest.mark.parametrize("kind", ["iso", "log", "harmonic", "relaxed"])
@pytest.mark.parametrize("shape", [(5, 2), (2, 5)], ids=["tall", "wide"])
def test_gradcheck_with_metrics(kind, shape):
    n_out, n_in = shape
    J = torch.randn(3, n_out, n_in, dtype=F64, requires_grad=True)
    # Metrics as A A^T + d I, so that finite differences stay on symmetric matrices.
    root_in = torch.randn(n_in, n_in, dtype=F64, requires_grad=True)
    root_out = torch.randn(3, n_out, n_out, dtype=F64, requires_grad=True)

    def value(J, root_in, root_out):
        G = root_in @ root_in.mT + n_in * torch.eye(n_in, dtype=F64)
        H = root_out @ root_out.mT + n_out * torch.eye(n_out, dtype=F64)
        return distortions(J, G, H)[kind]

    assert torch.autograd.gradcheck(value, (J, root_in, root_out), fast_mode=True)


@pytest.mark.parametrize("shape", [(8, 2), (2, 8)], ids=["tall", "wide"])
def test_non_identity_metrics_match_literal_pullback(shape):
    """The symmetric form has the spectrum of J^T H J G^-1 (tall) / J G^-1 J^T H (wide)."""
    n_out, n_in = shape
    J = torch.randn(4, n_out, n_in, dtype=F64)
    G, H = random_spd(n_in), random_spd(n_out, 4)
    if n_in <= n_out:
        literal = J.mT @ H @ J @ torch.linalg.inv(G)
    else:
        literal = J @ torch.linalg.inv(G) @ J.mT @ H
    assert not torch.allclose(literal, literal.mT)
    expected = torch.linalg.eigvals(literal).real.sort(-1, descending=True).values
    M = pullback_matrix(J, G, H)
    torch.testing.assert_close(M, M.mT)
    torch.testing.assert_close(pullback_eigenvalues(J, G, H), expected)
    torch.testing.assert_close(torch.linalg.eigvalsh(M).flip(-1), expected)
    # The trace forms hold for the literal, non-symmetric M as well.
    torch.testing.assert_close(iso_distortion(literal), ((expected - 1) ** 2).sum(-1))
    torch.testing.assert_close(iso_distortion(M), iso_distortion(literal))


def degenerate_jacobians() -> dict[str, torch.Tensor]:
    q = orthonormal(8, 2, batch=1, dtype=torch.float32)[0]
    nearly = torch.stack([q[:, 0], q[:, 0] + 1e-4 * q[:, 1]], -1)
    return {
        "identity": q,
        "scaled_identity": 3.0 * q,
        "repeated_column": torch.stack([q[:, 0], q[:, 0]], -1),
        "nearly_rank_deficient": nearly,
        "zero": torch.zeros(8, 2),
    }


@pytest.mark.parametrize("name", list(degenerate_jacobians()))
@pytest.mark.parametrize("wide", [False, True])
def test_degenerate_jacobians_finite_in_float32(name, wide):
    J = degenerate_jacobians()[name]
    J = (J.mT if wide else J).expand(4, -1, -1).clone().requires_grad_()
    for kind, value in distortions(J).items():
        assert torch.isfinite(value).all(), kind
        (grad,) = torch.autograd.grad(value.sum(), J, retain_graph=True)
        assert torch.isfinite(grad).all(), kind
    lam = pullback_eigenvalues(J.detach())
    assert torch.isfinite(condition_number(lam)).all()
    assert torch.isfinite(log_det(lam)).all()


def test_log_distortion_resolves_small_eigenvalues_in_float32():
    """Singular values of J keep lambda_min = 1e-8, which forming J^T J in float32 loses."""
    q = orthonormal(8, 2, batch=1)[0]
    J = q @ torch.diag(torch.tensor([1.0, 1e-4], dtype=F64)) @ orthonormal(2, 2, batch=1)[0]
    exact = iso_log_distortion(pullback_eigenvalues(J))
    torch.testing.assert_close(exact, torch.tensor(math.log(1e-8) ** 2, dtype=F64))
    ours = iso_log_distortion(pullback_eigenvalues(J.float()))
    torch.testing.assert_close(ours.double(), exact, rtol=1e-3, atol=0)


def small_mlp(n_in: int, n_out: int, activation: type[nn.Module] = nn.SELU) -> nn.Sequential:
    return nn.Sequential(
        MLP(in_features=n_in, out_features=n_out, num_cells=[16, 16], activation_class=activation),
        nn.Tanh(),
    ).double()


@pytest.mark.parametrize("n_in, n_out", [(2, 6), (6, 2)], ids=["tall", "wide"])
def test_jacobian_matches_autograd_in_both_modes(n_in, n_out):
    net = small_mlp(n_in, n_out)
    x = torch.randn(7, n_in, dtype=F64)
    expected = torch.stack([torch.autograd.functional.jacobian(net, point) for point in x])
    for reverse in (None, False, True):
        value, J = jacobian(net, x, reverse=reverse)
        torch.testing.assert_close(value, net(x))
        torch.testing.assert_close(J, expected)


def test_linear_stack_detection():
    body = [nn.Linear(8, 16), nn.SELU(), nn.Linear(16, 2)]
    stack = linear_stack(nn.Sequential(nn.Flatten(-2), nn.Sequential(*body), nn.Identity()))
    assert stack == body
    assert (
        linear_stack(nn.Sequential(*body, nn.Tanh(), nn.Unflatten(-1, (1, 2))))[-1].__class__
        is nn.Tanh
    )
    assert linear_stack(MLP(in_features=2, out_features=3, num_cells=[4])) is not None
    for rejected in (
        nn.Sequential(nn.Linear(2, 4), nn.ReLU(inplace=True), nn.Linear(4, 2)),
        nn.Sequential(nn.Linear(2, 4), nn.Dropout(0.1), nn.Linear(4, 2)),
        nn.Sequential(nn.Linear(2, 4), nn.GELU(), nn.Linear(4, 2)),
        nn.Sequential(nn.Linear(2, 4), nn.Flatten(), nn.Linear(4, 2)),
        nn.Sequential(nn.Tanh()),
        nn.Linear(2, 4),
    ):
        assert linear_stack(rejected) is None


ACTIVATIONS = [
    nn.SELU,
    nn.ReLU,
    nn.ELU,
    lambda: nn.ELU(alpha=0.5),
    nn.CELU,
    nn.LeakyReLU,
    nn.Tanh,
    nn.Sigmoid,
    lambda: nn.Softplus(beta=2.0, threshold=1.0),
    nn.SiLU,
]


@pytest.mark.parametrize("activation", ACTIVATIONS)
@pytest.mark.parametrize("n_in, n_out", [(2, 6), (6, 2)], ids=["tall", "wide"])
def test_linear_stack_jacobian_matches_torch_func(activation, n_in, n_out):
    net = small_mlp(n_in, n_out, activation)
    layers = linear_stack(net)
    x = torch.randn(9, n_in, dtype=F64)
    params = list(net.parameters())
    weights = torch.randn(9, n_out, n_in, dtype=F64)
    results = []
    for reverse in (False, True):
        value, J = linear_stack_jacobian(layers, x, reverse=reverse)
        results.append((value, J, torch.autograd.grad((J * weights).sum(), params)))
    value, J = jacobian(net, x)
    results.append((value, J, torch.autograd.grad((J * weights).sum(), params)))
    reference = results[-1]
    for value, J, grads in results[:-1]:
        torch.testing.assert_close(value, reference[0])
        torch.testing.assert_close(J, reference[1])
        for grad, grad_ref in zip(grads, reference[2], strict=True):
            torch.testing.assert_close(grad, grad_ref)


@pytest.mark.parametrize("scale", [0.5, 1.0, 3.0])
def test_geometry_summary_of_a_scaled_isometry(scale):
    J = scale * orthonormal(8, 2, batch=50)
    summary = geometry_summary(J)
    assert summary["iso"] == pytest.approx(2 * (scale**2 - 1) ** 2, abs=1e-9)
    assert summary["log"] == pytest.approx(2 * math.log(scale**2) ** 2, abs=1e-9)
    assert summary["harmonic"] == pytest.approx(2 * scale**2)
    assert summary["cond_median"] == pytest.approx(1.0) == summary["cond_p90"]


def test_geometry_summary_condition_number_quantiles():
    # Half the points have condition number 4 (singular values 2 and 1), half 100.
    q = orthonormal(8, 2, batch=1)[0]
    J = torch.stack(
        [q @ torch.diag(torch.tensor(s, dtype=F64)) for s in [(2.0, 1.0)] * 5 + [(10.0, 1.0)] * 5]
    )
    summary = geometry_summary(J)
    assert summary["cond_median"] == pytest.approx((4 + 100) / 2)  # between the two halves
    assert summary["cond_p90"] == pytest.approx(100.0)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_condition_number_of_degenerate_jacobians_is_large_and_finite(dtype):
    """J = 0 has no direction at all: never 0; rank 1: capped at the dtype's resolution."""
    resolution = torch.finfo(dtype).eps ** 2
    zero = torch.zeros(3, 8, 2, dtype=dtype)
    rank_one = torch.randn(3, 8, 1, dtype=dtype) @ torch.randn(3, 1, 2, dtype=dtype)
    for J in (zero, rank_one):
        cond = condition_number(pullback_eigenvalues(J))
        assert torch.isfinite(cond).all()
        assert (cond >= 0.5 / resolution).all()
        assert geometry_summary(J)["cond_median"] == pytest.approx(1 / resolution, rel=1e-3)
