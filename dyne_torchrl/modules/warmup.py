"""Random warm-up: uniform actions for the first ``agent.init_random_steps`` raw steps.

Fujimoto et al.'s TD3 (the MuJoCo settings of ``conf/env/halfcheetah.yaml`` and ``hopper.yaml``)
acts uniformly at random for its first 25k steps and trains only after them; the DynE reference
has no warm-up (``start_timesteps = 0``, the reacher default). For DynE-TD3 the warm-up draws the
latent uniformly from the box and still decodes it into a k-step plan, so the stored steps carry
their plan keys like every other step.
"""

from __future__ import annotations

from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from dyne_torchrl.modules.latent_box import LatentBox


class UniformActor(TensorDictModuleBase):
    """Writes an action drawn uniformly from ``[-bound, bound]^dim`` (or from the box ``bound``,
    a :class:`~dyne_torchrl.modules.latent_box.LatentBox`), one per batch row (the tensordict's
    batch shape; ``in_key`` gives the device)."""

    def __init__(self, dim: int, bound: float | LatentBox, in_key: NestedKey, out_key: NestedKey):
        super().__init__()
        self.dim, self.box = dim, LatentBox.of(bound)
        self.in_keys, self.out_keys = [in_key], [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        device = tensordict.get(self.in_keys[0]).device
        shape = (*tensordict.batch_size, self.dim)
        return tensordict.set(self.out_keys[0], self.box.uniform(shape, device))


class Warmup(TensorDictModuleBase):
    """Acts with ``random_policy`` while :attr:`random` is true, else with ``policy``.

    The training loop sets :attr:`random` from its raw-step count before each batch.
    """

    def __init__(self, policy: TensorDictModuleBase, random_policy: TensorDictModuleBase):
        super().__init__()
        self.policy, self.random_policy = policy, random_policy
        self.in_keys = list(dict.fromkeys([*policy.in_keys, *random_policy.in_keys]))
        self.out_keys = list(dict.fromkeys([*policy.out_keys, *random_policy.out_keys]))
        self.random = False

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return (self.random_policy if self.random else self.policy)(tensordict)
