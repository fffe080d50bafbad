"""Open-loop plan execution of DynE-TD3 (SPEC §5)."""

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from dyne_torchrl.envs import make_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import make_actor
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer

K = 4


class Counting(nn.Module):
    def __init__(self, inner):
        super().__init__()
        self.inner, self.calls = inner, 0

    def forward(self, observation):
        self.calls += 1
        return self.inner(observation)


def _setup(num_envs=None, episode_steps=6):
    torch.manual_seed(0)
    env = make_env("reacher_vertical", num_envs=num_envs, seed=0, max_episode_steps=episode_steps)
    env.append_transform(plan_primer(K, 2, 2))
    decoder = ActionDecoder(2, K)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 1.5)
    actor = make_actor(11, 2, 1.5, action_key="latent_action", hidden=(32,))
    counting = Counting(actor.module)
    actor = TensorDictModule(counting, in_keys=["observation"], out_keys=["latent_action"])
    return env, PlanExecutor(actor, decoder, noise_std=0.3, max_latent=1.5), counting, decoder


def test_plans_run_open_loop_and_restart_with_each_episode():
    env, policy, counting, decoder = _setup()
    check_env_specs(env)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(12, policy, break_when_any_done=False)
    assert rollout["plan_step"].squeeze(-1).tolist() == [0, 1, 2, 3, 0, 1, 0, 1, 2, 3, 0, 1]
    assert counting.calls == 4  # the actor is queried once per plan, not once per step
    latent = rollout["latent_action"]
    # Within a plan w is constant, and each raw action is the decoded plan's row i.
    assert torch.equal(latent[0], latent[3]) and not torch.equal(latent[3], latent[4])
    plan = decoder(rollout[:1].select("latent_action"))["action_sequence"][0]
    torch.testing.assert_close(rollout["action"][:4], plan)
    assert rollout["action"].abs().max() <= 1.0


def test_exploration_noise_only_in_random_mode_and_stays_in_the_box():
    env, policy, _, _ = _setup()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        greedy = env.rollout(4, policy)["latent_action"][0]
    env.set_seed(0)
    with set_exploration_type(ExplorationType.RANDOM):
        noisy = env.rollout(200, policy, break_when_any_done=False)["latent_action"]
    assert not torch.equal(noisy[0], greedy)
    assert noisy.abs().max() <= 1.5


def test_batched_envs_replan_independently():
    env, policy, counting, _ = _setup(num_envs=3, episode_steps=100)
    rollout = env.rollout(8, policy, break_when_any_done=False)
    assert rollout["plan_step"].shape == (3, 8, 1)
    assert rollout["plan_step"][:, :, 0].tolist() == [[0, 1, 2, 3, 0, 1, 2, 3]] * 3
    assert counting.calls == 2


def test_a_partial_reset_mid_plan_restarts_only_that_envs_plan():
    from torchrl.envs.utils import step_mdp

    env, policy, counting, _ = _setup(num_envs=3, episode_steps=100)
    td = env.reset()
    plan_steps, latents = [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for t in range(6):
            td = policy(td)
            plan_steps.append(td["plan_step"][:, 0].clone())
            latents.append(td["latent_action"].clone())
            td = step_mdp(env.step(td))
            if t == 1:  # env 1 alone starts a new episode, halfway through its plan
                td.set("_reset", torch.tensor([[False], [True], [False]]))
                td = env.reset(td)
    plan_steps = torch.stack(plan_steps, 1).tolist()
    assert plan_steps == [[0, 1, 2, 3, 0, 1], [0, 1, 0, 1, 2, 3], [0, 1, 2, 3, 0, 1]]
    assert counting.calls == 3  # t = 0 (all), t = 2 (env 1), t = 4 (envs 0 and 2)
    assert torch.equal(latents[2][0], latents[1][0])  # env 0 keeps its plan ...
    assert not torch.equal(latents[2][1], latents[1][1])  # ... env 1 has a new one
