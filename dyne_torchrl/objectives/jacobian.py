"""Jacobians of a map at a batch of points, for the isometric loss (eq. 8, 10) and the geometry
records: ``torch.func`` for any map, and a hand-propagated path for plain stacks of ``nn.Linear``
and elementwise activations (one matmul per layer, forward or reverse mode), which is what the
DynE encoder mean and decoder are (SPEC §4: about 2x the plain decoder step instead of 3-4x).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

# SELU's constants (Klambauer et al., 2017), as used by torch.nn.SELU.
_SELU_ALPHA = 1.6732632423543772848170429916717
_SELU_SCALE = 1.0507009873554804934193349852946

# d act / d z from the pre-activation z and the activation a = act(z), reusing a where it
# saves work. Branches are blended with a float mask rather than torch.where, whose CPU kernel
# (forward and backward) costs several times the arithmetic here.
_ACTIVATION_DERIVATIVES: dict[type[nn.Module], Callable[[Tensor, Tensor, nn.Module], Tensor]] = {
    nn.ReLU: lambda z, a, m: _positive(z),
    nn.LeakyReLU: lambda z, a, m: m.negative_slope + (1.0 - m.negative_slope) * _positive(z),
    nn.ELU: lambda z, a, m: 1.0 + _nonpositive(z) * (a + (m.alpha - 1.0)),
    nn.CELU: lambda z, a, m: 1.0 + _nonpositive(z) * (a / m.alpha),
    nn.SELU: lambda z, a, m: (
        _SELU_SCALE + _nonpositive(z) * (a + _SELU_SCALE * (_SELU_ALPHA - 1.0))
    ),
    nn.Tanh: lambda z, a, m: 1.0 - a * a,
    nn.Sigmoid: lambda z, a, m: a * (1.0 - a),
    # Softplus is linear above its threshold.
    nn.Softplus: lambda z, a, m: (
        torch.sigmoid(z * m.beta) * _nonpositive(z * m.beta - m.threshold)
        + _positive(z * m.beta - m.threshold)
    ),
    nn.SiLU: lambda z, a, m: torch.sigmoid(z) * (1.0 + z - a),
}


def _positive(z: Tensor) -> Tensor:
    return (z > 0).to(z.dtype)


def _nonpositive(z: Tensor) -> Tensor:
    return (z <= 0).to(z.dtype)


def jacobian(
    func: Callable[[Tensor], Tensor], x: Tensor, *, reverse: bool | None = None
) -> tuple[Tensor, Tensor]:
    """Value and Jacobian of ``func`` at each point of a batch, with ``torch.func`` under vmap.

    Args:
        func: maps one flat point ``(n_in,)`` to a flat output ``(n_out,)``.
        x: points, ``(N, n_in)``.
        reverse: reverse mode (``jacrev``, ``n_out`` pulls) instead of forward mode
            (``jacfwd``, ``n_in`` pushes). ``None`` picks the cheaper one by evaluating
            ``func`` once on ``x[0]``; ties go to forward mode, which keeps no tape.

    Returns:
        ``(f(x), J)`` of shapes ``(N, n_out)`` and ``(N, n_out, n_in)``.
    """
    if reverse is None:
        with torch.no_grad():
            reverse = func(x[0]).numel() < x.shape[-1]
    jac = torch.func.jacrev if reverse else torch.func.jacfwd

    def value_twice(point: Tensor) -> tuple[Tensor, Tensor]:
        value = func(point)
        return value, value

    J, value = torch.func.vmap(jac(value_twice, has_aux=True))(x)
    return value, J


def linear_stack(module: nn.Module) -> list[nn.Module] | None:
    """The layers of ``module`` if it is a plain stack of ``nn.Linear`` and activations.

    Accepted: an ``nn.Sequential`` (nested ones are unrolled, ``torchrl.modules.MLP`` is one)
    of ``nn.Linear`` and the elementwise activations of ``_ACTIVATION_DERIVATIVES`` (not in
    place, since their input is still needed), with an optional ``nn.Flatten`` first and
    ``nn.Unflatten`` last; those two only reshape one point's event and are dropped, as are
    ``nn.Identity`` layers. Returns ``None`` for anything else, so that callers fall back to
    :func:`jacobian`.
    """
    if not isinstance(module, nn.Sequential):
        return None
    layers = _unroll(module)
    if layers and isinstance(layers[0], nn.Flatten):
        layers = layers[1:]
    if layers and isinstance(layers[-1], nn.Unflatten):
        layers = layers[:-1]
    layers = [layer for layer in layers if not isinstance(layer, nn.Identity)]
    supported = all(
        isinstance(layer, nn.Linear)
        or (type(layer) in _ACTIVATION_DERIVATIVES and not getattr(layer, "inplace", False))
        for layer in layers
    )
    if not supported or not any(isinstance(layer, nn.Linear) for layer in layers):
        return None
    return layers


def _unroll(module: nn.Sequential) -> list[nn.Module]:
    layers = []
    for layer in module:
        layers.extend(_unroll(layer) if isinstance(layer, nn.Sequential) else [layer])
    return layers


def linear_stack_jacobian(
    layers: list[nn.Module], x: Tensor, *, reverse: bool = False
) -> tuple[Tensor, Tensor]:
    """Value and Jacobian of a :func:`linear_stack` at each point, propagated by hand.

    Forward mode carries the primal and the ``n_in`` tangents through the layers together:
    each ``nn.Linear`` is a single matmul over the stacked rows ``[x; t_1; ...; t_n]`` (the
    bias goes to the primal row only) and each activation scales the tangents by its
    derivative at the primal pre-activation. Reverse mode runs the primal pass, keeping each
    activation's derivative, then pulls the ``n_out`` cotangents back, one matmul per layer.
    Both are plain differentiable tensor ops, so autograd gives the parameter gradients of
    any loss of ``J``; they match :func:`jacobian` to float rounding.

    Args:
        layers: output of :func:`linear_stack`.
        x: points, ``(N, n_in)``.
        reverse: pull cotangents (cheaper when ``n_out < n_in``) instead of pushing tangents.

    Returns:
        ``(f(x), J)`` of shapes ``(N, n_out)`` and ``(N, n_out, n_in)``.
    """
    if reverse:
        return _reverse_mode(layers, x)
    return _forward_mode(layers, x)


def _forward_mode(layers: list[nn.Module], x: Tensor) -> tuple[Tensor, Tensor]:
    n_in = x.shape[-1]
    primal = x
    tangents = torch.eye(n_in, dtype=x.dtype, device=x.device).unsqueeze(1).expand(-1, len(x), -1)
    for layer in layers:
        if isinstance(layer, nn.Linear):
            rows = torch.cat([primal.unsqueeze(0), tangents]) @ layer.weight.mT
            primal, tangents = rows[0], rows[1:]
            if layer.bias is not None:
                primal = primal + layer.bias
        else:
            value = layer(primal)
            tangents = tangents * _ACTIVATION_DERIVATIVES[type(layer)](primal, value, layer)
            primal = value
    return primal, tangents.permute(1, 2, 0)


def _reverse_mode(layers: list[nn.Module], x: Tensor) -> tuple[Tensor, Tensor]:
    primal = x
    pullbacks = []
    for layer in layers:
        if isinstance(layer, nn.Linear):
            primal = F.linear(primal, layer.weight, layer.bias)
            pullbacks.append(layer.weight)
        else:
            value = layer(primal)
            pullbacks.append(_ACTIVATION_DERIVATIVES[type(layer)](primal, value, layer))
            primal = value
    n_out = primal.shape[-1]
    eye = torch.eye(n_out, dtype=x.dtype, device=x.device)
    cotangents = eye.unsqueeze(1).expand(-1, len(x), -1)
    for layer, pullback in zip(reversed(layers), reversed(pullbacks), strict=True):
        if isinstance(layer, nn.Linear):
            cotangents = cotangents @ pullback
        else:
            cotangents = cotangents * pullback
    return primal, cotangents.transpose(0, 1)
