"""A TorchRL transform that observes through a frozen SA-DynE state encoder (SPEC §6)."""

from __future__ import annotations

import copy

import torch
from tensordict import NestedKey, TensorDictBase
from torchrl.data import Composite, TensorSpec, Unbounded
from torchrl.envs import Transform

from dyne_torchrl.modules.state_action import StateEncoder


class StateEncoderTransform(Transform):
    """Writes ``mu(e_s(pixels))``, the frozen state encoder's mean, as the observation.

    S-DynE-TD3 and SA-DynE-TD3 run TD3 on this 100-d float vector instead of the physical
    state. Append it after the frame stack (``CatFrames``) of a pixel env.

    The encoder is copied, frozen (no gradient, BatchNorm in eval mode with its running
    statistics, whatever ``train()`` is later called on the env) and follows the transform's
    device (``env.to(device)``). Its input is moved to the encoder's device and the output back
    to the pixels' device, so a CPU-rendering env can use an encoder on a GPU. Works for any
    batch shape (batched envs, rollouts, replay-buffer samples).

    Args:
        encoder: a trained :class:`~dyne_torchrl.modules.state_action.StateEncoder`.
        in_key: the stacked frames, uint8 ``(*B, 3 * frame_stack, H, W)``.
        out_key: the embedding, float32 ``(*B, embed_dim)``.
        del_keys: drop ``in_key`` from the output (and its spec), so that replay buffers store
            400 bytes per step instead of 49 kB; ``CatFrames`` keeps its own frame buffer.
    """

    def __init__(
        self,
        encoder: StateEncoder,
        in_key: NestedKey = "pixels",
        out_key: NestedKey = "observation",
        del_keys: bool = True,
    ) -> None:
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        self.encoder = copy.deepcopy(encoder.mean_map().module).requires_grad_(False).eval()
        self.embed_dim = encoder.embed_dim
        self.del_keys = del_keys

    def train(self, mode: bool = True) -> StateEncoderTransform:
        # The encoder is frozen: BatchNorm must keep using its running statistics.
        super().train(mode)
        self.encoder.eval()
        return self

    @torch.no_grad()
    def _apply_transform(self, pixels: torch.Tensor) -> torch.Tensor:
        device = next(self.encoder.parameters()).device
        return self.encoder(pixels.to(device)).to(pixels.device)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict = super()._call(next_tensordict)
        if self.del_keys:
            next_tensordict = next_tensordict.exclude(*self.in_keys)
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        if not isinstance(observation_spec, Composite):
            raise ValueError(f"{type(self).__name__} needs a Composite observation spec.")
        observation_spec = observation_spec.clone()
        for in_key, out_key in zip(self.in_keys, self.out_keys, strict=True):
            pixels = observation_spec[in_key]
            observation_spec[out_key] = Unbounded(
                (*pixels.shape[:-3], self.embed_dim), dtype=torch.float32, device=pixels.device
            )
            if self.del_keys:
                del observation_spec[in_key]
        return observation_spec
