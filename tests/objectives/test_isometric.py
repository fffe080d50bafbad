"""IsometricLoss (seed eq. 8 and 10): closed forms, fast path, sampling, errors, composability."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, Actor, ValueOperator
from torchrl.objectives import SoftUpdate, TD3Loss

from dyne_torchrl.objectives.distortion import LOG_RELATIVE_FLOOR
from dyne_torchrl.objectives.isometric import IsometricLoss

F64 = torch.float64
KINDS = ["iso", "log", "harmonic", "relaxed"]
BATCH, K, ACTION_DIM = 16, 4, 2


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def linear_map(n_in: int, n_out: int, scale: float) -> TensorDictModule:
    """``x -> scale * Q x + b`` with Q of orthonormal columns (tall) or rows (wide)."""
    layer = nn.Linear(n_in, n_out, dtype=F64)
    q = torch.linalg.qr(torch.randn(max(n_in, n_out), min(n_in, n_out), dtype=F64)).Q
    with torch.no_grad():
        layer.weight.copy_(scale * (q if n_out >= n_in else q.mT))
    return TensorDictModule(nn.Sequential(layer), in_keys=["x"], out_keys=["y"])


def decoder(width: int = 32, dtype=F64) -> TensorDictModule:
    net = nn.Sequential(
        MLP(in_features=2, out_features=K * ACTION_DIM, num_cells=[width, width]),
        nn.Tanh(),
        nn.Unflatten(-1, (K, ACTION_DIM)),
    )
    net.to(dtype).apply(_selu_everywhere)
    return TensorDictModule(net, in_keys=["latent"], out_keys=["action_sequence"])


def _selu_everywhere(module: nn.Module) -> None:
    for name, child in module.named_children():
        if isinstance(child, nn.Tanh) and name != "1":
            setattr(module, name, nn.SELU())


def encoder_mean(width: int = 32, dtype=F64) -> TensorDictModule:
    net = nn.Sequential(
        nn.Flatten(-2),
        MLP(
            in_features=K * ACTION_DIM,
            out_features=2,
            num_cells=[width, width],
            activation_class=nn.SELU,
        ),
    )
    return TensorDictModule(net.to(dtype), in_keys=["action_sequence"], out_keys=["latent_mean"])


def batch(dtype=F64) -> TensorDict:
    return TensorDict(
        {
            "latent": torch.randn(BATCH, 2, dtype=dtype),
            "action_sequence": 2 * torch.rand(BATCH, K, ACTION_DIM, dtype=dtype) - 1,
            "other": torch.zeros(BATCH, 3, dtype=dtype),
        },
        [BATCH],
    )


@pytest.mark.parametrize("fast_path", [True, False])
@pytest.mark.parametrize("n_in, n_out", [(2, 8), (8, 2)], ids=["tall", "wide"])
@pytest.mark.parametrize("scale", [1.0, 0.5, 2.0])
def test_scaled_isometry_closed_forms(fast_path, n_in, n_out, scale):
    n = min(n_in, n_out)
    data = TensorDict({"x": torch.randn(BATCH, n_in, dtype=F64)}, [BATCH])
    expected = {
        "iso": n * (scale**2 - 1) ** 2,
        # Every eigenvalue is scale^2; the training floor shifts each by 1e-3 times their mean.
        "log": n * math.log(scale**2 * (1 + LOG_RELATIVE_FLOOR)) ** 2,
        "harmonic": n * scale**2,
        "relaxed": 1 / n,
    }
    for kind, value in expected.items():
        loss = IsometricLoss(
            linear_map(n_in, n_out, scale), kind=kind, coeff=0.5, fast_path=fast_path
        )
        assert loss.uses_fast_path is fast_path
        out = loss(data)
        torch.testing.assert_close(out["loss_iso"], torch.tensor(0.5 * value, dtype=F64))
        torch.testing.assert_close(out["distortion"], torch.tensor(value, dtype=F64))
        torch.testing.assert_close(out["condition_number"], torch.tensor(1.0, dtype=F64))
        torch.testing.assert_close(
            out["logdet_std"], torch.tensor(0.0, dtype=F64), atol=1e-12, rtol=0
        )


def grads_of(loss: IsometricLoss, module: TensorDictModule, data: TensorDict):
    out = loss(data)
    # The last bias of the encoder mean does not move its Jacobian: a zero gradient.
    params = list(module.parameters())
    return out, torch.autograd.grad(
        out["loss_iso"], params, allow_unused=True, materialize_grads=True
    )


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("make_map", [decoder, encoder_mean], ids=["decoder", "encoder_mean"])
def test_fast_path_matches_torch_func(kind, make_map):
    module, data = make_map(), batch()
    fast = IsometricLoss(module, kind=kind)
    generic = IsometricLoss(module, kind=kind, fast_path=False)
    assert fast.uses_fast_path and not generic.uses_fast_path
    (out_fast, grads_fast), (out_generic, grads_generic) = (
        grads_of(loss, module, data) for loss in (fast, generic)
    )
    for key in fast.out_keys:
        torch.testing.assert_close(out_fast[key], out_generic[key])
    for grad_fast, grad_generic in zip(grads_fast, grads_generic, strict=True):
        torch.testing.assert_close(grad_fast, grad_generic)


def test_fast_path_in_float32_matches_torch_func():
    module, data = decoder(dtype=torch.float32), batch(torch.float32)
    (out_fast, grads_fast), (out_generic, grads_generic) = (
        grads_of(IsometricLoss(module, fast_path=fast), module, data) for fast in (True, False)
    )
    torch.testing.assert_close(out_fast["loss_iso"], out_generic["loss_iso"])
    for grad_fast, grad_generic in zip(grads_fast, grads_generic, strict=True):
        torch.testing.assert_close(grad_fast, grad_generic, rtol=1e-4, atol=1e-6)


def test_general_module_uses_torch_func():
    net = nn.Sequential(nn.Linear(2, 8, dtype=F64), nn.GELU())
    module = TensorDictModule(net, in_keys=["latent"], out_keys=["y"])
    loss, data = IsometricLoss(module), batch()
    assert not loss.uses_fast_path
    out = loss(data)
    # Eq. 11 by hand: autograd's Jacobian at each point, an eigensolver on J^T J.
    J = torch.stack([torch.autograd.functional.jacobian(net, x) for x in data["latent"]])
    expected = ((torch.linalg.eigvalsh(J.mT @ J) - 1) ** 2).sum(-1).mean()
    torch.testing.assert_close(out["distortion"], expected)
    sequence = TensorDictSequential(module)
    torch.testing.assert_close(IsometricLoss(sequence)(data)["loss_iso"], out["loss_iso"])


def literal_iso(J: torch.Tensor, G: torch.Tensor, H: torch.Tensor) -> torch.Tensor:
    """Eq. 11 from the eigenvalues of the literal J^T H J G^-1 of a tall map."""
    lam = torch.linalg.eigvals(J.mT @ H @ J @ torch.linalg.inv(G)).real
    return ((lam - 1) ** 2).sum(-1)


def test_constant_and_callable_metrics():
    module = linear_map(2, 8, 1.0)
    J = module.module[0].weight.detach()
    x = torch.randn(BATCH, 2, dtype=F64)
    data = TensorDict({"x": x}, [BATCH])
    a, b = torch.randn(2, 2, dtype=F64), torch.randn(8, 8, dtype=F64)
    G, H = a @ a.T + torch.eye(2, dtype=F64), b @ b.T + torch.eye(8, dtype=F64)
    out = IsometricLoss(module, metric_in=G, metric_out=H)(data)
    torch.testing.assert_close(out["loss_iso"], literal_iso(J, G, H))

    # H(f(x)) receives the flat outputs: a conformal metric (1 + |y|^2) I.
    def conformal(y):
        return (1 + y.square().sum(-1))[:, None, None] * torch.eye(8, dtype=F64)

    out = IsometricLoss(module, metric_out=conformal)(data)
    y = module(data.clone())["y"]
    expected = literal_iso(J, torch.eye(2, dtype=F64), conformal(y)).mean()
    torch.testing.assert_close(out["loss_iso"], expected)


class PointRecorder:
    """An identity metric that records the points the loss is evaluated at."""

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        self.points = points
        return torch.eye(points.shape[-1], dtype=points.dtype).expand(len(points), -1, -1)


@pytest.mark.parametrize("sampling", ["data", "mixup", "box"])
def test_sampling(sampling):
    recorder = PointRecorder()
    latent = torch.rand(BATCH, 2, dtype=F64)
    data = TensorDict({"latent": latent}, [BATCH])
    loss = IsometricLoss(decoder(), sampling=sampling, metric_in=recorder, bound=0.3)
    assert torch.isfinite(loss(data)["loss_iso"])
    points = recorder.points
    assert points.shape == (BATCH, 2)
    if sampling == "data":
        torch.testing.assert_close(points, latent)
    elif sampling == "mixup":
        # a in [-0.2, 1.2] mixes points of [0, 1]^2 into [-0.2, 1.2]^2.
        assert not torch.allclose(points, latent)
        assert (points >= -0.2).all() and (points <= 1.2).all()
    else:
        assert (points.abs() <= 0.3).all()
        assert points.std() > 0.05
    torch.testing.assert_close(data["latent"], latent)


def test_sequence_points_and_batch_dims():
    module = encoder_mean()
    points = 2 * torch.rand(3, 5, K, ACTION_DIM, dtype=F64) - 1
    by_batch = IsometricLoss(module)(TensorDict({"action_sequence": points}, [3, 5]))
    by_event = IsometricLoss(module, in_event_dims=2)(TensorDict({"action_sequence": points}, []))
    flat = TensorDict({"action_sequence": points.reshape(15, K, ACTION_DIM)}, [15])
    for out in (by_batch, by_event):
        torch.testing.assert_close(out["loss_iso"], IsometricLoss(module)(flat)["loss_iso"])


def test_set_keys_and_in_keys():
    loss = IsometricLoss(decoder())
    assert loss.in_keys == ["latent"]
    loss.set_keys(point="whitened")
    assert loss.in_keys == ["whitened"]
    out = loss(TensorDict({"whitened": torch.randn(BATCH, 2, dtype=F64)}, [BATCH]))
    assert set(out.keys()) == set(loss.out_keys)
    loss.set_keys(point=None)
    assert loss.in_keys == ["latent"]


def test_loss_leaves_input_untouched_and_trains_only_the_map():
    module, data = decoder(), batch()
    data["latent"].requires_grad_(True)
    before = data.clone()
    out = IsometricLoss(module, coeff=2.0)(data)
    out["loss_iso"].backward()
    assert set(data.keys()) == set(before.keys())
    assert (data == before).all()
    assert data["latent"].grad is None
    assert all(p.grad is not None for p in module.parameters())
    diagnostics = ("distortion", "iso_distortion", "condition_number", "logdet_std")
    assert not any(out[key].requires_grad for key in diagnostics)


@pytest.mark.parametrize("fast_path", [True, False])
def test_write_output_shares_the_primal(fast_path):
    module = decoder()
    data = TensorDict({"latent": torch.randn(3, 5, 2, dtype=F64)}, [3, 5])
    loss = IsometricLoss(module, write_output=True, fast_path=fast_path)
    loss(data)
    shared = data["action_sequence"]
    expected = module(data.select("latent"))["action_sequence"]
    assert shared.shape == (3, 5, K, ACTION_DIM)
    torch.testing.assert_close(shared, expected)
    params = list(module.parameters())
    grads = torch.autograd.grad(shared.sum(), params)
    for grad, grad_ref in zip(grads, torch.autograd.grad(expected.sum(), params), strict=True):
        torch.testing.assert_close(grad, grad_ref)
    with pytest.raises(ValueError, match="write_output"):
        IsometricLoss(module, write_output=True, sampling="mixup")


def test_coeff_is_schedulable_and_dtype_follows_loss():
    module = decoder(dtype=torch.float32)
    loss = IsometricLoss(module, coeff=1.0)
    data = batch(torch.float32)
    value = loss(data)["distortion"]
    loss.coeff = 0.25
    torch.testing.assert_close(loss(data)["loss_iso"], 0.25 * value)
    loss.double()
    assert loss(batch())["loss_iso"].dtype == F64


@pytest.mark.parametrize("kind", KINDS)
def test_degenerate_maps_are_finite_in_float32(kind):
    # A map whose two input directions collapse onto one (rank 1), and a constant map.
    rank_one = nn.Linear(2, 8)
    with torch.no_grad():
        rank_one.weight[:, 1] = rank_one.weight[:, 0]
    constant = nn.Linear(2, 8)
    with torch.no_grad():
        constant.weight.zero_()
    data = batch(torch.float32)
    for layer in (rank_one, constant):
        module = TensorDictModule(nn.Sequential(layer), in_keys=["latent"], out_keys=["y"])
        out = IsometricLoss(module, kind=kind)(data)
        assert all(torch.isfinite(out[key]) for key in out.keys())
        out["loss_iso"].backward()
        assert torch.isfinite(layer.weight.grad).all()


def test_clear_errors():
    module = decoder()
    with pytest.raises(ValueError, match=r"'iso', 'log', 'harmonic', 'relaxed'"):
        IsometricLoss(module, kind="isometric")
    with pytest.raises(ValueError, match="sampling"):
        IsometricLoss(module, sampling="grid")
    with pytest.raises(ValueError, match="bound"):
        IsometricLoss(module, sampling="box")
    with pytest.raises(TypeError, match="TensorDictModule"):
        IsometricLoss(nn.Linear(2, 8))
    two_inputs = TensorDictModule(lambda a, b: a + b, in_keys=["a", "b"], out_keys=["c"])
    with pytest.raises(ValueError, match="one in_key"):
        IsometricLoss(two_inputs)
    loss = IsometricLoss(module)
    with pytest.raises(KeyError, match="set_keys"):
        loss(TensorDict({"z": torch.randn(BATCH, 2, dtype=F64)}, [BATCH]))
    with pytest.raises(ValueError, match="in_event_dims"):
        loss(TensorDict({"latent": torch.randn(BATCH, 2, dtype=F64)}, [BATCH, 2]))


def test_one_step_with_td3_loss():
    """IsometricLoss on the actor, summed with TorchRL's TD3Loss, trains both."""
    n_obs, n_act = 5, 2
    spec = Bounded(-torch.ones(n_act), torch.ones(n_act), (n_act,))
    actor = Actor(
        nn.Sequential(nn.Linear(n_obs, 16), nn.SELU(), nn.Linear(16, n_act), nn.Tanh()),
        in_keys=["observation"],
        spec=spec,
    )
    qvalue = ValueOperator(
        MLP(in_features=n_obs + n_act, out_features=1, num_cells=[16]),
        in_keys=["observation", "action"],
    )
    td3 = TD3Loss(actor, qvalue, action_spec=spec)
    target_update = SoftUpdate(td3, tau=0.005)
    iso = IsometricLoss(actor, kind="log", coeff=0.1)
    assert iso.uses_fast_path
    params = list({id(p): p for p in [*td3.parameters(), *iso.parameters()]}.values())
    assert {id(p) for p in iso.parameters()} <= {id(p) for p in actor.parameters()}
    optimizer = torch.optim.Adam(params, lr=1e-2)
    data = TensorDict(
        {
            "observation": torch.randn(BATCH, n_obs),
            "action": spec.rand((BATCH,)),
            ("next", "observation"): torch.randn(BATCH, n_obs),
            ("next", "reward"): torch.randn(BATCH, 1),
            ("next", "done"): torch.zeros(BATCH, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(BATCH, 1, dtype=torch.bool),
        },
        [BATCH],
    )
    before = [p.detach().clone() for p in params]
    losses = td3(data).update(iso(data))
    total = sum(value for key, value in losses.items() if key.startswith("loss_"))
    assert {"loss_actor", "loss_qvalue", "loss_iso"} <= set(losses.keys())
    assert all(torch.isfinite(value).all() for value in losses.values())
    optimizer.zero_grad()
    total.backward()
    optimizer.step()
    target_update.step()
    assert all(not torch.equal(b, p) for b, p in zip(before, params, strict=True))
    assert all(torch.isfinite(p).all() for p in params)


@pytest.mark.parametrize("kind", KINDS)
def test_sum_reduction_is_the_mean_times_the_batch(kind):
    module, data = decoder(), batch()
    mean = IsometricLoss(module, kind=kind, coeff=1e-3)(data)
    summed = IsometricLoss(module, kind=kind, coeff=1e-3, reduction="sum")(data)
    torch.testing.assert_close(summed["loss_iso"], BATCH * mean["loss_iso"])
    torch.testing.assert_close(summed["distortion"], mean["distortion"])  # diagnostics: means
    with pytest.raises(ValueError, match="reduction"):
        IsometricLoss(module, reduction="max")


def test_log_floor_bounds_the_gradient_near_rank_deficiency():
    """Eq. 12's gradient in a singular value sigma is 4 log(sigma^2) / sigma: at sigma = 1e-4
    about 1e5, unbounded as sigma -> 0; the relative floor bounds it by ~2 |log f| / sqrt(f)."""
    linear = nn.Linear(2, 8, bias=False, dtype=F64)
    with torch.no_grad():
        q = torch.linalg.qr(torch.randn(8, 2, dtype=F64)).Q
        linear.weight.copy_(q @ torch.diag(torch.tensor([1.0, 1e-6], dtype=F64)))
    module = TensorDictModule(linear, in_keys=["latent"], out_keys=["y"])
    data = batch()
    norms = {}
    for floor in (0.0, LOG_RELATIVE_FLOOR):
        loss = IsometricLoss(module, kind="log", coeff=1.0, log_floor=floor)
        (grad,) = torch.autograd.grad(loss(data)["loss_iso"], [linear.weight])
        norms[floor] = float(grad.norm())
    assert norms[0.0] > 1e6  # 4 |log 1e-12| / 1e-6 ~ 1e8 in the collapsed direction
    f = LOG_RELATIVE_FLOOR * 0.5  # the mean eigenvalue is about (1 + 0) / 2
    assert norms[LOG_RELATIVE_FLOOR] < 4 * abs(math.log(f)) / math.sqrt(f)
    # Near sigma = 0 every eigenvalue loss's gradient in sigma scales with dlambda/dsigma = 2 sigma
    # (iso's too): the floored loss still pushes, just without eq. 12's blow-up.
    assert norms[LOG_RELATIVE_FLOOR] > 0
