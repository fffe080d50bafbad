"""Isometric regularization of an action encoder or decoder (seed eq. 8 and 10, with 11-13)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Literal

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase, dispatch
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.objectives.common import LossModule

from dyne_torchrl.objectives.distortion import (
    LOG_RELATIVE_FLOOR,
    condition_number,
    iso_distortion,
    iso_harmonic_distortion,
    iso_log_distortion,
    log_det,
    pullback_eigenvalues,
    pullback_matrix,
    relaxed_distortion,
)
from dyne_torchrl.objectives.iso_settings import KINDS, REDUCTIONS, SAMPLINGS, IsoSettings
from dyne_torchrl.objectives.jacobian import jacobian, linear_stack, linear_stack_jacobian

Metric = Tensor | Callable[[Tensor], Tensor] | None


# Batch values of the kinds computed from M; "log" goes through the eigenvalues.
_BATCH_DISTORTIONS: dict[str, Callable[[Tensor], Tensor]] = {
    "iso": lambda M: iso_distortion(M).mean(),
    "harmonic": lambda M: iso_harmonic_distortion(M).mean(),
    "relaxed": relaxed_distortion,
}


class IsometricLoss(LossModule):
    """``L_isometry(f, H, G)`` of eq. 8 (encoder) and eq. 10 (decoder), weighted by ``nu``.

    For a map ``f`` (``map_module``) with Jacobian ``J`` at ``x``, penalizes the eigenvalues
    ``lambda_i`` of the ``n x n`` pullback matrix, ``n = min(dim X, dim Y)``: ``J^T H J G^-1``
    for a tall map (the decoder ``d_a``, latent -> action sequence) and ``J G^-1 J^T H`` for a
    wide one (the encoder mean ``mu`` of ``e_a``, action sequence -> latent), whose
    ``dim X x dim X`` version has ``dim X - dim Y`` eigenvalues that are zero for any map
    (see :mod:`dyne_torchrl.objectives.distortion`). ``kind`` picks the distortion:

    - ``"iso"``: ``sum_i (lambda_i - 1)^2`` (eq. 11);
    - ``"log"``: ``sum_i log^2 lambda_i`` (eq. 12, iso-log);
    - ``"harmonic"``: ``Tr M`` (eq. 13, iso-harmonic; minimized by a constant map, so a
      smoothness penalty held up only by the reconstruction term);
    - ``"relaxed"``: IRVAE's scale-invariant ``E[Tr M^2] / E[Tr M]^2`` over the batch.

    ``loss_iso`` is ``coeff`` times the batch mean of the per-point distortion (the batch
    value for ``"relaxed"``) with ``reduction="mean"``, the paper's ``E[.]`` and the seed's code;
    ``reduction="sum"`` multiplies it by the batch size ``N``, the reduction of DynE's own losses
    (eq. 1-2 and the decoder's norm term are sums over the batch). ``coeff`` under ``"sum"`` is
    thus worth ``N`` times ``coeff`` under ``"mean"``: the seed's ``nu_d = 1e-4`` (mean) equals
    ``nu_d = 7.8e-7`` (sum) at batch 128. Against the decoder's norm term (``eta = 1e-4`` times a
    sum over the batch and the k steps), each point's distortion under ``"mean"`` with
    ``nu_d = eta`` weighs ``N`` times less than each of its steps' norms.

    The other entries are unweighted and detached, to show whether the geometry changed:
    ``distortion`` (the chosen kind's), ``iso_distortion`` (eq. 11 for every kind, so runs can
    be compared), the mean ``condition_number`` ``lambda_max / lambda_min`` and
    ``logdet_std``, the spread of ``log det M`` over the points (Nazari et al., ICML 2023,
    penalize its variance).

    Points are data: no gradient flows into them, only into the map's parameters. The loss
    reads the point entry and, unless ``write_output`` is set, writes nothing into the input
    tensordict, so it can be summed with other losses computed on the same batch.

    When the map's module is a plain stack of ``nn.Linear`` and elementwise activations
    (:func:`~dyne_torchrl.objectives.jacobian.linear_stack`), ``J`` is propagated by hand
    together with the primal, one matmul per layer, in forward mode for ``dim X <= dim Y``
    and reverse mode otherwise; any other module goes through ``torch.func`` (``jacfwd`` or
    ``jacrev`` under ``vmap``), which ``fast_path=False`` forces. Both give the same values
    and gradients.

    Args:
        map_module: the map ``f``, a TensorDictModule with one in_key (a point of X) and one
            out_key. Points and outputs may have several event dimensions (e.g. an action
            sequence ``(k, action_dim)``); they are flattened.
        kind: one of ``"iso"``, ``"log"``, ``"harmonic"``, ``"relaxed"``.
        coeff: the weight ``nu_e`` or ``nu_d`` (Table 1: ``1e-3`` encoder, ``1e-4``
            decoder). A buffer: ``loss.coeff = value`` updates it in place.
        metric_in: ``G`` on flat X: ``None`` (identity, as in the paper), a constant SPD
            matrix ``(dim X, dim X)``, or a callable mapping the flat points ``(N, dim X)``
            to ``(N, dim X, dim X)``.
        metric_out: ``H`` on flat Y, likewise; a callable receives the flat outputs
            ``f(x)``, ``(N, dim Y)``, as ``H(f(x))`` in eq. 11-13.
        reduction: ``"mean"`` (default) or ``"sum"`` over the batch, see above.
        sampling: where the loss is evaluated. ``"data"``: the batch's points; ``"mixup"``:
            ``a x + (1 - a) x_perm`` with ``x_perm`` a permutation of the batch and
            ``a ~ U[mixup_range]`` per point (as in IRVAE); ``"box"``: as many points,
            uniform in ``[-bound, bound]^dim X`` (e.g. the TD3 actor's latent box).

    Keyword Args:
        bound: half-width of the box for ``sampling="box"``, a float or a tensor that
            broadcasts to flat X.
        log_floor: the relative floor of iso-log's eigenvalues
            (:func:`~dyne_torchrl.objectives.distortion.iso_log_distortion`), which bounds its
            gradient near rank deficiency. Defaults to ``LOG_RELATIVE_FLOOR`` (1e-3).
        mixup_range: the interval ``a`` is drawn from. Defaults to ``(-0.2, 1.2)``.
        in_event_dims: how many trailing dimensions of the point entry make one point.
            Defaults to all the dimensions after the tensordict's batch dimensions.
        fast_path: use the hand-propagated Jacobian of plain Linear stacks. Defaults to
            ``True``.
        write_output: also write ``f(x)``, with its graph, into the input tensordict at the
            map's out_key, replacing any entry there as running the map on it would (mind
            data stored under the same name). The Jacobian pass computes ``f(x)`` anyway, so
            a loss summed with this one (the reconstruction of eq. 9) can read it instead of
            running the map a second time (for the decoder, about a fifth of the regularized
            step's matrix products). Only with ``sampling="data"``.
            Defaults to ``False``.

    Examples:
        >>> from torch import nn
        >>> decoder = TensorDictModule(
        ...     nn.Sequential(nn.Linear(2, 64), nn.SELU(), nn.Linear(64, 8), nn.Tanh(),
        ...                   nn.Unflatten(-1, (4, 2))),
        ...     in_keys=["latent"], out_keys=["action_seq"])
        >>> loss = IsometricLoss(decoder, kind="iso", coeff=1e-4)
        >>> loss(TensorDict({"latent": torch.randn(128, 2)}, [128]))["loss_iso"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys.

        Attributes:
            point (NestedKey): where the points of X are read. Defaults to ``None``, which
                means the map's in_key.
        """

        point: NestedKey | None = None

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys: ClassVar[list[str]] = [
        "loss_iso",
        "distortion",
        "iso_distortion",
        "condition_number",
        "logdet_std",
    ]
    _schedulable_buffers = frozenset({"coeff"})

    map_module: TensorDictModule
    map_module_params: TensorDictParams
    target_map_module_params: TensorDictParams

    @classmethod
    def from_settings(
        cls, map_module: TensorDictModuleBase, settings: IsoSettings, map_name: str, **kwargs
    ) -> IsometricLoss:
        """The loss that ``settings`` (the ``iso`` group) put on the map ``map_name``:
        ``"encoder"`` (eq. 8, weight ν_e) or ``"decoder"`` (eq. 10, ν_d), with its kind,
        sampling and reduction; ``kwargs`` are the other arguments (``metric_in``, ``bound``,
        ``write_output``, ...)."""
        if not settings.regularizes(map_name):
            raise ValueError(
                f"iso.target={settings.target} does not regularize the {map_name}: its loss "
                "has no weight. Check settings.regularizes(map_name) first."
            )
        return cls(
            map_module,
            kind=settings.kind,
            coeff=settings.coeff(map_name),
            sampling=settings.sampling,
            reduction=settings.reduction,
            **kwargs,
        )

    def __init__(
        self,
        map_module: TensorDictModuleBase,
        kind: Literal["iso", "log", "harmonic", "relaxed"] = "iso",
        coeff: float = 1.0,
        metric_in: Metric = None,
        metric_out: Metric = None,
        sampling: Literal["data", "mixup", "box"] = "data",
        *,
        reduction: Literal["mean", "sum"] = "mean",
        log_floor: float = LOG_RELATIVE_FLOOR,
        bound: float | Tensor | None = None,
        mixup_range: tuple[float, float] = (-0.2, 1.2),
        in_event_dims: int | None = None,
        fast_path: bool = True,
        write_output: bool = False,
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"Unknown isometric loss kind {kind!r}; valid kinds are {KINDS}.")
        if sampling not in SAMPLINGS:
            raise ValueError(f"Unknown sampling {sampling!r}; valid samplings are {SAMPLINGS}.")
        if reduction not in REDUCTIONS:
            raise ValueError(f"Unknown reduction {reduction!r}; valid reductions are {REDUCTIONS}.")
        if sampling == "box" and bound is None:
            raise ValueError("sampling='box' needs the box half-width `bound`.")
        if write_output and sampling != "data":
            raise ValueError(
                f"write_output needs sampling='data': with {sampling!r} the map is evaluated "
                "away from the batch's points."
            )
        if not isinstance(map_module, TensorDictModuleBase):
            raise TypeError(
                f"IsometricLoss needs a TensorDictModule, got {type(map_module).__name__}; "
                "wrap it, e.g. TensorDictModule(net, in_keys=['latent'], out_keys=['action'])."
            )
        if len(map_module.in_keys) != 1 or len(map_module.out_keys) != 1:
            raise ValueError(
                "IsometricLoss needs a map with exactly one in_key and one out_key, got "
                f"in_keys={map_module.in_keys} and out_keys={map_module.out_keys}."
            )
        if in_event_dims is not None and in_event_dims < 1:
            raise ValueError(f"in_event_dims must be at least 1, got {in_event_dims}.")
        super().__init__()
        self.convert_to_functional(map_module, "map_module")
        self.kind = kind
        self.sampling = sampling
        self.reduction = reduction
        self.log_floor = log_floor
        self.mixup_range = mixup_range
        self.in_event_dims = in_event_dims
        self.write_output = write_output
        # One point's output shape per point shape, for write_output.
        self._output_shapes: dict[torch.Size, torch.Size] = {}
        self.register_coeff_buffer("coeff", coeff)
        self.register_buffer(
            "bound", None if bound is None else torch.as_tensor(bound, dtype=torch.float32)
        )
        self._register_metric("metric_in", metric_in)
        self._register_metric("metric_out", metric_out)
        module = getattr(map_module, "module", None)
        self._layers = linear_stack(module) if fast_path and module is not None else None
        if self._layers is not None:
            linears = [layer for layer in self._layers if isinstance(layer, nn.Linear)]
            self._stack_dims = (linears[0].in_features, linears[-1].out_features)

    def _register_metric(self, name: str, metric: Metric) -> None:
        # Constant metrics are buffers so that they follow the loss across devices.
        if isinstance(metric, Tensor):
            self.register_buffer(name, metric)
        else:
            setattr(self, name, metric)

    @property
    def uses_fast_path(self) -> bool:
        """Whether the map qualifies for the hand-propagated Jacobian."""
        return self._layers is not None

    @property
    def _point_key(self) -> NestedKey:
        key = self.tensor_keys.point
        return self.map_module.in_keys[0] if key is None else key

    @property
    def in_keys(self) -> list[NestedKey]:
        return [self._point_key]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Evaluates ``L_isometry`` on the batch's points (or samples drawn from them).

        Args:
            tensordict: holds the points at the ``point`` key (the map's in_key unless set
                with :meth:`set_keys`).

        Returns:
            A TensorDict with ``loss_iso`` and the detached diagnostics.
        """
        x, batch_shape, in_shape = self._points(tensordict)
        with self.map_module_params.to_module(self.map_module, preserve_module_state=False):
            y, J = self._jacobian(x, in_shape)
            if self.write_output:
                out_shape = self._output_shape(x, in_shape)
                tensordict.set(self.map_module.out_keys[0], y.reshape(*batch_shape, *out_shape))
        G = self._metric_at(self.metric_in, x)
        H = self._metric_at(self.metric_out, y)
        M = pullback_matrix(J, G, H)
        if self.kind == "log":
            eigenvalues = pullback_eigenvalues(J, G, H)
            value = iso_log_distortion(eigenvalues, self.log_floor).mean()
        else:
            value = _BATCH_DISTORTIONS[self.kind](M)
            with torch.no_grad():
                eigenvalues = pullback_eigenvalues(J, G, H)
        with torch.no_grad():
            diagnostics = {
                "distortion": value.detach(),
                "iso_distortion": iso_distortion(M).mean(),
                "condition_number": condition_number(eigenvalues).mean(),
                "logdet_std": log_det(eigenvalues).std(correction=0),
            }
        scale = len(x) if self.reduction == "sum" else 1
        return TensorDict({"loss_iso": self.coeff * scale * value, **diagnostics}, batch_size=[])

    def _points(self, tensordict: TensorDictBase) -> tuple[Tensor, torch.Size, torch.Size]:
        """Flat points ``(N, dim X)`` where the loss is evaluated, the batch and point shapes."""
        key = self._point_key
        points = tensordict.get(key, default=None)
        if points is None:
            raise KeyError(
                f"IsometricLoss reads its points at {key!r}, which the tensordict lacks "
                f"(keys: {list(tensordict.keys(True, True))}); point it elsewhere with "
                "loss.set_keys(point=...)."
            )
        event_dims = self.in_event_dims
        if event_dims is None:
            event_dims = points.ndim - tensordict.batch_dims
        if event_dims < 1 or event_dims > points.ndim:
            raise ValueError(
                f"Cannot tell one point from the batch in {key!r} of shape "
                f"{tuple(points.shape)} with tensordict batch size {tuple(tensordict.batch_size)}; "
                "give the tensordict a batch size or pass in_event_dims."
            )
        batch_shape = points.shape[: points.ndim - event_dims]
        in_shape = points.shape[points.ndim - event_dims :]
        x = points.detach().reshape(-1, in_shape.numel())
        if self.sampling == "mixup":
            low, high = self.mixup_range
            a = torch.empty(len(x), 1, dtype=x.dtype, device=x.device).uniform_(low, high)
            x = a * x + (1 - a) * x[torch.randperm(len(x), device=x.device)]
        elif self.sampling == "box":
            bound = self.bound.to(x.dtype)
            x = (2 * torch.rand_like(x) - 1) * bound
        return x, batch_shape, in_shape

    def _output_shape(self, x: Tensor, in_shape: torch.Size) -> torch.Size:
        if in_shape not in self._output_shapes:
            with torch.no_grad():
                output = self.map_module(x[:1].reshape(1, *in_shape))
            self._output_shapes[in_shape] = output.shape[1:]
        return self._output_shapes[in_shape]

    def _jacobian(self, x: Tensor, in_shape: torch.Size) -> tuple[Tensor, Tensor]:
        # A stack whose first Linear does not read the flat point (no leading Flatten for a
        # multi-dimensional point) is not the flat map; torch.func handles it as it is.
        if self._layers is not None and self._stack_dims[0] == x.shape[-1]:
            n_in, n_out = self._stack_dims
            return linear_stack_jacobian(self._layers, x, reverse=n_out < n_in)

        def func(point: Tensor) -> Tensor:
            # A batch of one, so that modules written for batches see one.
            return self.map_module(point.reshape(1, *in_shape)).reshape(-1)

        return jacobian(func, x)

    @staticmethod
    def _metric_at(metric: Metric, points: Tensor) -> Tensor | None:
        return metric(points) if callable(metric) else metric
