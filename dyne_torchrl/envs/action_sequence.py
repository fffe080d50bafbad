"""``ActionSequenceDecode``: DynE's decoder put on the env, so any TorchRL algorithm acts in the
latent action space (the semi-MDP of DynE, Whitney et al. 2020, §3-4).

One step of the transformed env takes a whitened latent ``w`` in ``[-max_e, max_e]^d``, decodes
it into ``k`` raw actions ``d_a(w) = a_{0:k}`` (eq. 3's decoder) and executes them on the env
below one after another, stopping early for an env whose episode ends. The step returns what the
last executed raw step returned (observation, done flags, ``step_count``, ...), with

- ``reward``: the sum of the executed steps' rewards, ``sum_j r_j``;
- ``raw_steps``: how many raw steps were executed, ``n`` (``k`` unless the episode ended);
- ``discounted_reward`` (when ``gamma`` is given): ``sum_j gamma^j r_j``.

With ``discounted_reward`` as the reward and ``raw_steps`` as ``steps_to_next_obs``, a TorchRL
TD estimator's target is ``sum_j gamma^j r_j + gamma^n V(s')``: the exact target of the k-step
plan (the one DynE-TD3's eq. 4-5 use, ``dyne_torchrl.data.plan_returns``). Without them it is
``sum_j r_j + gamma V(s')``, a plain MDP over latent steps.

DynE-TD3 itself does not use this transform: eq. 4 needs every raw step with its plan step ``i``,
which :class:`~dyne_torchrl.modules.plan.PlanExecutor` provides by acting one raw step at a time.
"""

from __future__ import annotations

import copy

import torch
from tensordict import NestedKey, TensorDictBase
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded
from torchrl.envs import Transform

from dyne_torchrl.modules.action_embedding import ActionDecoder

RAW_STEPS = "raw_steps"
DISCOUNTED_REWARD = "discounted_reward"


class ActionSequenceDecode(Transform):
    """Decode each latent action into ``k`` raw actions and execute them on the env below.

    Append it last (after ``CatFrames`` and a
    :class:`~dyne_torchrl.envs.StateEncoderTransform` from pixels): transforms before it see
    every raw step, transforms after it one step per latent action.

    The transformed env's action spec is the decoder's latent box ``[-max_e, max_e]^d``
    (``max_e = decoder.max_embedding``). Raw-step budgets stay countable: ``raw_steps`` of each
    latent step, and the base env's ``step_count`` within an episode.

    Early ends rely on the base env skipping the sub-envs whose episode ended (TorchRL's
    ``"_step"`` partial-step mask): :class:`~dyne_torchrl.envs.ReacherEnv`, ``SerialEnv`` and
    ``ParallelEnv`` do. Each sub-env's output is the one of its own last executed raw step, so
    transforms before this one need not honour the mask.

    Args:
        decoder: a trained :class:`~dyne_torchrl.modules.action_embedding.ActionDecoder` with
            its latent statistics (``train_or_load_embedding(...).decoder``). It is copied and
            frozen, and follows the env's device.
        gamma: the per-raw-step discount of ``discounted_reward``; ``None`` writes no such key.
        action_key: the action of the env below, and the latent action of this env.
        reward_key, done_key: the env's reward and done entries.
        raw_steps_key, discounted_reward_key: where the count and the discounted sum go (under
            ``"next"`` after a step; zero after a reset).
    """

    def __init__(
        self,
        decoder: ActionDecoder,
        gamma: float | None = None,
        *,
        action_key: NestedKey = "action",
        reward_key: NestedKey = "reward",
        done_key: NestedKey = "done",
        raw_steps_key: NestedKey = RAW_STEPS,
        discounted_reward_key: NestedKey = DISCOUNTED_REWARD,
    ) -> None:
        if not isinstance(decoder, ActionDecoder):
            raise TypeError(
                f"ActionSequenceDecode needs an ActionDecoder, got {type(decoder).__name__}; "
                "use train_or_load_embedding(...).decoder."
            )
        if not decoder.has_latent_stats:
            raise ValueError(
                "The decoder has no latent statistics (max_embedding is NaN), so the latent box "
                "is unknown: use a trained decoder (train_or_load_embedding(...).decoder)."
            )
        if gamma is not None and not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}.")
        super().__init__(in_keys_inv=[action_key], out_keys_inv=[action_key])
        self.decoder = copy.deepcopy(decoder).requires_grad_(False).eval()
        self.k, self.latent_dim = decoder.k, decoder.embed_dim
        self.max_latent = float(decoder.max_embedding)
        self.gamma = gamma
        self.action_key, self.reward_key, self.done_key = action_key, reward_key, done_key
        self.raw_steps_key, self.discounted_reward_key = raw_steps_key, discounted_reward_key
        self._pending: dict | None = None  # the running sums between _inv_call and _step

    def train(self, mode: bool = True) -> ActionSequenceDecode:
        super().train(mode)
        self.decoder.eval()  # frozen whatever the env's mode
        return self

    # -- the decode ----------------------------------------------------------------------------
    @torch.no_grad()
    def decode(self, latent: torch.Tensor) -> torch.Tensor:
        """The raw actions ``(*B, k, action_dim)`` of whitened latents ``(*B, d)``."""
        if latent.shape[-1:] != (self.latent_dim,):
            raise ValueError(
                f"ActionSequenceDecode: the latent action has shape {tuple(latent.shape)}; "
                f"expected (*batch, {self.latent_dim}) (the decoder's latent size)."
            )
        if not torch.isfinite(latent).all():
            raise ValueError(
                "ActionSequenceDecode: the latent action contains NaN or inf; the env was not "
                "stepped. Check the policy's output."
            )
        device = self.decoder.latent_std.device
        return self.decoder.module(latent.to(device, torch.float32)).to(latent.device)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        # Raw steps 0 .. k-2 run here through the env below; the last one is the transformed
        # env's own base step, whose output reaches `_step` (TorchRL's MultiAction does the same).
        parent = self.parent
        shape = tensordict.batch_size
        actions = self.decode(tensordict.get(self.action_key))
        given = tensordict.get("_step", None)
        active = torch.ones(shape, dtype=torch.bool, device=tensordict.device)
        if given is not None:
            active = given.reshape(shape).to(active.device)
        reward_shape = parent.full_reward_spec[self.reward_key].shape
        zeros = torch.zeros(reward_shape, device=tensordict.device)
        pending = {
            "reward": zeros,
            "discounted": zeros.clone(),
            "steps": torch.zeros(reward_shape, dtype=torch.int64, device=tensordict.device),
            "finished": None,  # rows: the output of the last raw step of envs that ended
        }
        td = tensordict
        for i in range(self.k - 1):
            td.set(self.action_key, actions[..., i, :])
            self._set_mask(td, active)
            td = parent.step(td)
            step_out = td.get("next")
            self._accumulate(pending, step_out, active, i)
            ended = active & step_out.get(self.done_key).reshape(shape)
            if ended.any():
                finished = pending["finished"]
                rows = step_out.clone()
                pending["finished"] = rows if finished is None else finished.where(~ended, rows)
            active = active & ~ended
            td = parent.step_mdp(td)
            if not active.any():
                break
        pending["active"] = active
        pending["index"] = i + 1 if self.k > 1 else 0
        self._pending = pending
        td.set(self.action_key, actions[..., self.k - 1, :])
        self._set_mask(td, active)
        if not active.any():
            # Every episode ended early: TorchRL skips the base step and copies the root's
            # entries into "next", so the root gets the step's result now.
            td.update(self._result(pending["finished"]))
        return td

    @staticmethod
    def _set_mask(td: TensorDictBase, active: torch.Tensor) -> None:
        if active.all():
            td.pop("_step", None)
        else:
            td.set("_step", active)

    def _accumulate(
        self, pending: dict, step_out: TensorDictBase, active: torch.Tensor, index: int
    ) -> None:
        live = active.reshape(
            pending["reward"].shape[: active.ndim] + (1,) * (pending["reward"].ndim - active.ndim)
        )
        reward = torch.where(live, step_out.get(self.reward_key), 0.0)
        pending["reward"] = pending["reward"] + reward
        if self.gamma is not None:
            pending["discounted"] = pending["discounted"] + self.gamma**index * reward
        pending["steps"] = pending["steps"] + live.to(torch.int64)

    def _result(self, step_out: TensorDictBase) -> TensorDictBase:
        """``step_out`` with the sums of the whole latent step."""
        pending, self._pending = self._pending, None
        step_out.set(self.reward_key, pending["reward"].to(step_out.get(self.reward_key).dtype))
        step_out.set(self.raw_steps_key, pending["steps"])
        if self.gamma is not None:
            step_out.set(self.discounted_reward_key, pending["discounted"])
        return step_out

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        pending = self._pending
        if pending is None:
            raise RuntimeError(
                "ActionSequenceDecode stepped without its inverse pass: step the transformed env "
                "(env.step / rollout / a collector), not the env below it."
            )
        active = pending["active"]
        self._accumulate(pending, next_tensordict, active, pending["index"])
        finished = pending["finished"]
        if finished is not None and not active.all():
            # Envs that ended before the last raw step report their own last raw step.
            common = [
                key for key in finished.keys(True, True) if key in next_tensordict.keys(True, True)
            ]
            next_tensordict.update(
                finished.select(*common).where(~active, next_tensordict.select(*common))
            )
        return self._result(next_tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        self._pending = None
        shape = self.parent.full_reward_spec[self.reward_key].shape
        device = tensordict_reset.device
        tensordict_reset.set(
            self.raw_steps_key, torch.zeros(shape, dtype=torch.int64, device=device)
        )
        if self.gamma is not None:
            tensordict_reset.set(self.discounted_reward_key, torch.zeros(shape, device=device))
        return tensordict_reset

    # -- specs ---------------------------------------------------------------------------------
    def transform_input_spec(self, input_spec: TensorSpec) -> TensorSpec:
        action_spec = input_spec["full_action_spec"]
        raw = action_spec[self.action_key]
        action_spec[self.action_key] = Bounded(
            -self.max_latent,
            self.max_latent,
            shape=(*raw.shape[:-1], self.latent_dim),
            dtype=torch.float32,
            device=raw.device,
        )
        input_spec["full_action_spec"] = action_spec
        return input_spec

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        if not isinstance(observation_spec, Composite):
            raise ValueError(f"{type(self).__name__} needs a Composite observation spec.")
        reward = self.parent.full_reward_spec[self.reward_key]
        observation_spec[self.raw_steps_key] = Bounded(
            0, self.k, shape=reward.shape, dtype=torch.int64, device=reward.device
        )
        if self.gamma is not None:
            observation_spec[self.discounted_reward_key] = Unbounded(
                reward.shape, dtype=torch.float32, device=reward.device
            )
        return observation_spec
