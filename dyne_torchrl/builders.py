"""``make_*`` builders the scripts call (TorchRL sota style): one per part, each returning a real
TorchRL object built from the Hydra config.

The agent is ``cfg.agent.name``: ``td3`` (raw actions, Fujimoto et al.), ``dyne_td3`` (latent
actions of a DynE decoder, eq. 4-5) or ``pixel_td3`` (TD3 with conv encoders on raw pixels). All
share networks, noise, optimizers and schedule. ``dyne_sac`` (``sota_scripts/dyne_sac.py``) is
TorchRL's SAC, unchanged, on the env with :class:`~dyne_torchrl.envs.ActionSequenceDecode`.
From pixels (``obs=pixels``, SPEC §6), ``td3`` and ``dyne_td3`` observe through the frozen state
encoder of the pixel embedding (``embedding=pixels``): S-DynE-TD3 and SA-DynE-TD3.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Callable
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.modules import (
    MLP,
    AdditiveGaussianModule,
    NormalParamExtractor,
    ProbabilisticActor,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives import SACLoss, SoftUpdate, TD3Loss, ValueEstimators

from dyne_torchrl.config import ConfigError, observation_problems, raise_problems
from dyne_torchrl.data.plan_returns import STEPS_TO_NEXT_OBS, PlanReturns
from dyne_torchrl.embedding import (
    EmbeddingConfig,
    PixelEmbeddingConfig,
    embedding_figures,
    train_or_load_embedding,
    train_or_load_pixel_embedding,
)
from dyne_torchrl.envs import (
    ActionSequenceDecode,
    StateEncoderTransform,
    make_env,
)
from dyne_torchrl.envs.action_sequence import DISCOUNTED_REWARD, RAW_STEPS
from dyne_torchrl.lean_update import (
    LeanTD3Update,
    ReplaySampler,
    UnsupportedNetworkError,
    require_cuda,
    sampler_roles,
)
from dyne_torchrl.modules.agents import PixelEncoder, make_actor, make_critic
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer
from dyne_torchrl.modules.state_action import StateEncoder
from dyne_torchrl.modules.warmup import UniformActor, Warmup
from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

log = logging.getLogger(__name__)

AGENTS = ("td3", "dyne_td3", "pixel_td3")
LOGGERS = ("csv", "wandb", "tensorboard")
UPDATES = ("auto", "lean", "torchrl")  # agent.update
LATENT_AGENTS = ("dyne_td3", "dyne_sac")  # act through a DynE decoder
LATENT_KEY = "latent_action"
PLAN_STEP_KEY = "plan_step"


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def check_observation(cfg: DictConfig, agent: str | None = None) -> str:
    """Checks that ``env``, ``obs`` and ``embedding`` fit (and ``agent``, if given): the rules
    of :func:`~dyne_torchrl.config.observation_problems`; returns ``obs``."""
    raise_problems(observation_problems(cfg, agent))
    return cfg.obs.name


def check_agent(cfg: DictConfig) -> str:
    """Checks that ``agent``, ``obs`` and ``embedding`` fit; returns the agent's name."""
    name = cfg.agent.name
    if name not in AGENTS:
        raise ConfigError(f"Unknown agent {name!r}. Valid agents: {', '.join(AGENTS)}.")
    check_observation(cfg, name)
    return name


def make_embedding(cfg: DictConfig, agent: str, device: torch.device, run_dir: Path):
    """``(decoder, state_encoder, geometry)`` of the run's embedding, trained once per config
    and cached in ``cfg.cache_dir``; the parts ``agent`` does not use are None.

    From states, DynE's decoder (latent-action agents only). From pixels, SA-DynE's frozen state
    encoder, which every env observes through (S-DynE-TD3, SA-DynE-TD3; its per-epoch
    reconstruction PNGs go to ``run_dir/renders``), and its decoder for latent-action agents.
    ``pixel_td3`` needs none. ``geometry``: the embedding's figures for the dashboard.
    """
    latent = agent in LATENT_AGENTS
    if cfg.obs.name == "pixels" and agent != "pixel_td3":
        embedding = train_or_load_pixel_embedding(
            PixelEmbeddingConfig.from_hydra(cfg), cfg.cache_dir, device, run_dir / "renders"
        )
        log.info("SA-DynE embedding: %s, decoder: %s", embedding.model_dir, embedding.decoder_dir)
        decoder = frozen(embedding.decoder) if latent else None
        geometry = embedding_figures(embedding.geometry) if latent else {}
        return decoder, embedding.model.state_encoder, geometry
    if latent:
        embedding = train_or_load_embedding(EmbeddingConfig.from_hydra(cfg), cfg.cache_dir, device)
        return frozen(embedding.decoder), None, embedding_figures(embedding.geometry)
    return None, None, {}


def make_rl_env(
    cfg: DictConfig,
    decoder=None,
    num_envs: int | None = None,
    seed: int = 0,
    device=None,
    state_encoder: StateEncoder | None = None,
):
    """The env of ``cfg.env`` and ``cfg.obs``, with the plan state when acting via a decoder.

    ``device`` is where its tensors live: the policy's device for envs that ``rollout`` drives
    directly (evaluation, videos); collectors move data themselves.

    ``obs=pixels`` stacks ``cfg.obs.frame_stack`` frames of ``cfg.obs.image_size``; with
    ``state_encoder`` (S-/SA-DynE-TD3) the observation is its frozen mean, 100-d, and the pixels
    are dropped; without one (``agent=pixel_td3`` only) the observation stays ``"pixels"``.
    """
    obs = cfg.obs.name
    if obs == "pixels" and state_encoder is None and cfg.agent.name != "pixel_td3":
        raise ValueError(
            f"agent={cfg.agent.name} from pixels observes through the pixel embedding's state "
            "encoder: pass state_encoder."
        )
    if state_encoder is not None and (
        obs != "pixels"
        or (state_encoder.frame_stack, state_encoder.image_size)
        != (cfg.obs.frame_stack, cfg.obs.image_size)
    ):
        raise ValueError(
            "state_encoder needs obs=pixels with its frame_stack and image_size, "
            f"{state_encoder.frame_stack} and {state_encoder.image_size}."
        )
    frames = {}
    if obs == "pixels":
        frames = {"frame_stack": cfg.obs.frame_stack, "image_size": cfg.obs.image_size}
    env = make_env(
        cfg.env.name,
        obs=obs,
        num_envs=num_envs,
        seed=seed,
        device=device,
        max_episode_steps=cfg.env.max_episode_steps,
        **frames,
    )
    if state_encoder is not None:
        env.append_transform(StateEncoderTransform(state_encoder))
    if decoder is not None:
        # Last: the plan state is carried by the env, after every observation transform.
        env.append_transform(plan_primer(decoder.k, decoder.embed_dim, decoder.action_dim))
    return env


def make_latent_env(
    cfg: DictConfig,
    decoder,
    num_envs: int | None = None,
    seed: int = 0,
    device=None,
    state_encoder: StateEncoder | None = None,
) -> TransformedEnv:
    """The env of :func:`make_rl_env` acting through ``decoder``: its actions are DynE latents,
    each executed as ``k`` raw steps (:class:`~dyne_torchrl.envs.ActionSequenceDecode`, with the
    discounted reward of ``cfg.agent.gamma`` per raw step)."""
    env = make_rl_env(cfg, None, num_envs, seed, device, state_encoder)
    env.append_transform(ActionSequenceDecode(decoder, gamma=cfg.agent.gamma))
    return env


SAC_TARGETS = ("semi_mdp", "latent")


def make_sac(cfg: DictConfig, env: TransformedEnv) -> tuple[SACLoss, ProbabilisticActor]:
    """TorchRL's SAC (Haarnoja et al. 2018) on ``env``'s latent actions: a tanh-Gaussian actor
    on the latent box, two Q networks, the entropy weight learnt towards ``-d``; TD(0) targets.

    ``cfg.agent.target``: ``semi_mdp`` (default) bootstraps the exact k-step target
    ``sum_j gamma^j r_j + gamma^n Q(s', a')`` from the transform's ``discounted_reward`` and
    ``raw_steps``; ``latent`` treats latent steps as plain MDP steps, ``sum_j r_j +
    gamma^k Q(s', a')``.
    """
    agent = cfg.agent
    if agent.target not in SAC_TARGETS:
        raise ValueError(
            f"Unknown agent.target {agent.target!r}. Valid values: {', '.join(SAC_TARGETS)}."
        )
    spec = env.action_spec_unbatched  # SAC's target entropy is -d, not -(batch x d)
    observation_dim = env.observation_spec["observation"].shape[-1]
    latent_dim = spec.shape[-1]
    hidden = list(agent.hidden)
    actor_net = torch.nn.Sequential(
        MLP(in_features=observation_dim, out_features=2 * latent_dim, num_cells=hidden),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
        return_log_prob=False,
    )
    qvalue = ValueOperator(
        MLP(in_features=observation_dim + latent_dim, out_features=1, num_cells=hidden),
        in_keys=["observation", "action"],
    )
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=agent.alpha_init,
        action_spec=spec,
        delay_qvalue=True,
    )
    k = env.transform[-1].k
    if agent.target == "semi_mdp":
        loss.make_value_estimator(ValueEstimators.TD0, gamma=agent.gamma)
        loss.set_keys(reward=DISCOUNTED_REWARD)
        loss.value_estimator.set_keys(steps_to_next_obs=("next", RAW_STEPS))
    else:
        loss.make_value_estimator(ValueEstimators.TD0, gamma=agent.gamma**k)
    return loss, actor


@dataclasses.dataclass
class Agent:
    """What the training loop needs of an agent."""

    loss: TD3Loss
    exploration_policy: torch.nn.Module  # collects data (noisy)
    policy: torch.nn.Module  # the same, greedy under ExplorationType.DETERMINISTIC
    target_updater: SoftUpdate
    plan_returns: PlanReturns | None  # DynE-TD3 only: the data side of eq. 4
    stored_keys: tuple  # the entries the replay buffer keeps

    def transitions(self, batch: TensorDictBase) -> TensorDictBase | None:
        """The replay entries of a collected batch: raw steps (TD3), or DynE-TD3's plan
        remainders (eq. 4's data side; ``None`` until a plan has ended), flattened."""
        stored = batch if self.plan_returns is None else self.plan_returns(batch)
        return None if stored is None else stored.reshape(-1).select(*self.stored_keys)

    def act_randomly(self, random: bool) -> None:
        """Collect the next batch with uniform actions (``agent.init_random_steps``) or not."""
        if isinstance(self.exploration_policy, Warmup):
            self.exploration_policy.random = random


def make_collector(cfg: DictConfig, env: TransformedEnv, policy, device: torch.device) -> Collector:
    """TorchRL's collector of batches of ``cfg.agent.frames_per_batch`` raw steps on ``env``,
    until the caller stops iterating.

    Unbounded on purpose: a collector that reaches its ``total_frames`` closes its env, and the
    training loop steps the same env with one collector per segment between checkpoints
    (``dyne_torchrl.run_loop``; shut each down with ``close_env=False``).
    """
    return Collector(
        env,
        policy,
        frames_per_batch=cfg.agent.frames_per_batch,
        total_frames=-1,
        device=device,
        # Our policies keep no per-episode state that InitTracker would reset (the plan
        # executor carries its own): nothing to append to the env.
        auto_register_policy_transforms=False,
    )


def _pixel_encoder(cfg: DictConfig, env: TransformedEnv) -> PixelEncoder | None:
    """A new conv encoder of ``env``'s pixels for ``pixel_td3``; None for the other agents."""
    if cfg.agent.name != "pixel_td3":
        return None
    channels, _, size = env.observation_spec["pixels"].shape[-3:]
    return PixelEncoder(channels // 3, size, cfg.agent.features, cfg.agent.encoder_hidden)


def make_agent(cfg: DictConfig, env: TransformedEnv, decoder=None) -> Agent:
    """The agent of ``cfg.agent.name``: :func:`make_td3_agent` (``td3``, ``pixel_td3``) or
    :func:`make_dyne_td3_agent` (``dyne_td3``, on ``decoder``'s latent actions)."""
    if check_agent(cfg) == "dyne_td3":
        return make_dyne_td3_agent(cfg, env, decoder)
    return make_td3_agent(cfg, env)


def _td3_settings(agent_cfg: DictConfig) -> dict:
    """The TD3 loss settings both agents share: target smoothing and the critic's distance."""
    names = ("policy_noise", "noise_clip", "loss_function")
    return {name: agent_cfg[name] for name in names}


def _next_keys(obs_key: str) -> list[tuple[str, str]]:
    return [("next", k) for k in (obs_key, "reward", "done", "terminated")]


def _finish(
    cfg: DictConfig, loss, *, exploration, policy, random_policy, plan_returns, stored
) -> Agent:
    """The :class:`Agent`, with the uniform warm-up of ``agent.init_random_steps`` when set."""
    if cfg.agent.init_random_steps:
        exploration = Warmup(exploration, random_policy)  # dyne_td3.py sets .random
    target_updater = SoftUpdate(loss, tau=cfg.agent.tau)
    return Agent(loss, exploration, policy, target_updater, plan_returns, stored)


def make_td3_agent(cfg: DictConfig, env: TransformedEnv) -> Agent:
    """TD3 on raw actions (Fujimoto et al.; SPEC §5), from states or, as ``pixel_td3``, pixels.

    ``pixel_td3`` is TD3 whose actor and twin critics each see the uint8 pixels through a conv
    encoder of their own (:class:`~dyne_torchrl.modules.agents.PixelEncoder`), trained end to
    end by their own loss. Separate encoders, rather than SAC-AE/DrQ's critic encoder shared
    (detached) with the actor, because TorchRL's ``TD3Loss`` shares parameters the other way
    round (parameters of the actor that the critic also uses enter the critic detached, so the
    critic loss would never train a shared encoder): separate ones keep ``TD3Loss``, the
    optimizers, the target update and the update step as they are, for about three times the
    convolutions of a shared encoder. ``TD3Loss`` draws the two critics' encoders independently.
    """
    agent_cfg = cfg.agent
    if agent_cfg.name not in ("td3", "pixel_td3"):
        raise ValueError(f"make_td3_agent builds td3 and pixel_td3, not {agent_cfg.name!r}.")
    pixels = agent_cfg.name == "pixel_td3"
    obs_key = "pixels" if pixels else "observation"
    obs_dim = agent_cfg.features if pixels else env.observation_spec[obs_key].shape[-1]
    hidden = tuple(agent_cfg.hidden)
    action_spec = env.action_spec_unbatched
    action_dim = action_spec.shape[-1]
    actor = make_actor(
        obs_dim, action_dim, 1.0, obs_key, hidden=hidden, encoder=_pixel_encoder(cfg, env)
    )
    critic = make_critic(
        obs_dim, action_dim, obs_key, hidden=hidden, encoder=_pixel_encoder(cfg, env)
    )
    loss = TD3Loss(actor, critic, action_spec=action_spec, **_td3_settings(agent_cfg))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=agent_cfg.gamma)
    sigma = agent_cfg.exploration_noise
    noise = AdditiveGaussianModule(
        action_spec, sigma_init=sigma, sigma_end=sigma, annealing_num_steps=1
    )
    exploration = TensorDictSequential(actor, noise)
    random_policy = UniformActor(action_dim, 1.0, obs_key, "action")
    stored = (obs_key, "action", *_next_keys(obs_key))
    return _finish(
        cfg,
        loss,
        exploration=exploration,
        policy=actor,
        random_policy=random_policy,
        plan_returns=None,
        stored=stored,
    )


def make_dyne_td3_agent(cfg: DictConfig, env: TransformedEnv, decoder) -> Agent:
    """DynE-TD3 (eq. 4-5, SPEC §5): TD3 on the whitened latent actions of ``decoder``, acting
    through k-step open-loop plans (:class:`~dyne_torchrl.modules.plan.PlanExecutor`) and
    learning from plan remainders (:class:`~dyne_torchrl.data.plan_returns.PlanReturns`)."""
    if decoder is None:
        raise ValueError("agent=dyne_td3 needs a trained action decoder.")
    agent_cfg = cfg.agent
    obs_dim, hidden = env.observation_spec["observation"].shape[-1], tuple(agent_cfg.hidden)
    max_latent = float(decoder.max_embedding)
    latent_dim = decoder.embed_dim
    actor = make_actor(obs_dim, latent_dim, max_latent, action_key=LATENT_KEY, hidden=hidden)
    critic = make_critic(
        obs_dim, latent_dim, action_key=LATENT_KEY, plan_step_key=PLAN_STEP_KEY, hidden=hidden
    )
    loss = DynETD3Loss(
        actor,
        critic,
        max_latent=max_latent,
        k=decoder.k,
        gamma=agent_cfg.gamma,
        latent_key=LATENT_KEY,
        plan_step_key=PLAN_STEP_KEY,
        **_td3_settings(agent_cfg),
    )
    # Exploration noise is scaled to the latent box (the reference's 0.1 * max_e).
    exploration = PlanExecutor(actor, decoder, agent_cfg.exploration_noise * max_latent, max_latent)
    uniform = UniformActor(latent_dim, max_latent, "observation", LATENT_KEY)
    random_policy = PlanExecutor(uniform, decoder, 0.0, max_latent)
    plan_returns = PlanReturns(decoder.k, agent_cfg.gamma, plan_step_key=PLAN_STEP_KEY)
    stored = (
        "observation",
        LATENT_KEY,
        PLAN_STEP_KEY,
        STEPS_TO_NEXT_OBS,
        *_next_keys("observation"),
    )
    return _finish(
        cfg,
        loss,
        exploration=exploration,
        policy=exploration,  # the same executor, greedy under DETERMINISTIC exploration
        random_policy=random_policy,
        plan_returns=plan_returns,
        stored=stored,
    )


def make_replay_buffer(cfg: DictConfig, device: torch.device) -> TensorDictReplayBuffer:
    """Uniform replay over every stored raw step (SPEC §5: batch 100)."""
    storage = LazyTensorStorage(int(min(cfg.agent.buffer_size, cfg.total_steps)), device=device)
    return TensorDictReplayBuffer(storage=storage, batch_size=cfg.agent.batch_size)


def make_optimizers(cfg: DictConfig, loss: TD3Loss):
    """Adam for the critic and the actor (the reference's lr 1e-3 each).

    The fused kernel does the same maths as the default one in one pass over all parameters.
    With ``agent.cudagraphs`` the optimizers keep their step counts on the GPU
    (``capturable``), so that a recorded CUDA graph can replay their steps.
    """

    def trainable(params):
        return [p for p in params.values(True, True) if p.requires_grad]

    critic_params = trainable(loss.qvalue_network_params)
    capturable = bool(cfg.agent.get("cudagraphs", False))
    if capturable:  # checked before Adam is built: capturable state must live on the GPU
        require_cuda(critic_params[0].device)
    options = {"fused": True, "capturable": capturable}
    critic = torch.optim.Adam(critic_params, lr=cfg.agent.lr_critic, **options)
    actor = torch.optim.Adam(trainable(loss.actor_network_params), lr=cfg.agent.lr_actor, **options)
    return critic, actor


def make_update(
    loss: TD3Loss,
    critic_optimizer: torch.optim.Optimizer,
    actor_optimizer: torch.optim.Optimizer,
    target_updater: SoftUpdate,
    policy_delay: int = 2,
) -> Callable[[TensorDictBase, int], dict[str, torch.Tensor]]:
    """One TD3 / DynE-TD3 update: a critic step, and every ``policy_delay`` updates an actor step
    (eq. 5) followed by the soft target update (the reference updates targets with the actor)."""

    def update(batch: TensorDictBase, index: int) -> dict[str, torch.Tensor]:
        critic_loss, _ = loss.value_loss(batch)
        critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_optimizer.step()
        out = {"critic_loss": critic_loss.detach()}
        if index % policy_delay == 0:
            actor_loss, _ = loss.actor_loss(batch)
            actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            actor_optimizer.step()
            target_updater.step()
            out["actor_loss"] = actor_loss.detach()
        return out

    return update


def make_update_step(cfg: DictConfig, agent, replay_buffer, critic_optimizer, actor_optimizer):
    """The update and the replay sampling the script runs, per ``cfg.agent.update``:

    - ``lean``: :class:`~dyne_torchrl.lean_update.LeanTD3Update` on the loss's parameters and a
      :class:`~dyne_torchrl.lean_update.ReplaySampler` (the same maths, about 1.8x faster here);
      ``agent.compile`` and, on CUDA, ``agent.cudagraphs`` apply to it;
    - ``torchrl``: ``TD3Loss.value_loss`` / ``actor_loss`` + ``SoftUpdate`` on
      ``replay_buffer.sample()`` (:func:`make_update`), for networks the lean path does not know;
    - ``auto``: ``lean`` when the agent's networks are the MLPs of ``modules.agents``.

    Returns ``(update, sample)``: ``update(sample(), index)`` is one update.
    """
    agent_cfg = cfg.agent
    mode = agent_cfg.get("update", "auto")
    if mode not in UPDATES:
        raise ValueError(f"Unknown agent.update {mode!r}. Valid values: {', '.join(UPDATES)}.")
    fast = {"compile": bool(agent_cfg.get("compile", False))}
    fast["cudagraphs"] = bool(agent_cfg.get("cudagraphs", False))
    if mode != "torchrl":
        try:
            update = LeanTD3Update(
                agent.loss,
                critic_optimizer,
                actor_optimizer,
                tau=agent_cfg.tau,
                policy_delay=agent_cfg.policy_delay,
                gamma=agent_cfg.gamma,
                **fast,
            )
        except UnsupportedNetworkError:
            if mode == "lean":
                raise
            log.info("agent.update=auto: these networks take the TorchRL update (TD3Loss).")
        else:
            roles = sampler_roles(update, agent.stored_keys)
            return update, ReplaySampler(replay_buffer, roles, agent_cfg.batch_size)
    if any(fast.values()):
        flags = " and ".join(f"agent.{name}" for name, on in fast.items() if on)
        raise ValueError(
            f"{flags} apply to the lean update only (agent.update=lean, or auto with the MLP "
            "agents of dyne_torchrl.modules.agents); set them to false for this agent."
        )
    update = make_update(
        agent.loss, critic_optimizer, actor_optimizer, agent.target_updater, agent_cfg.policy_delay
    )
    return update, replay_buffer.sample


def run_group(cfg: DictConfig) -> str:
    """The variant a run belongs to, the same for all its seeds: env, obs, agent, iso kind,
    target and weights (wandb's ``group``, so that a dashboard aggregates seeds)."""
    parts = [cfg.env.name, cfg.obs.name]
    agent = OmegaConf.select(cfg, "agent.name")
    if agent is not None:
        parts.append(agent)
    iso = cfg.iso
    if iso.kind is None or agent in ("td3", "pixel_td3"):
        parts.append("iso-none")
    else:
        parts.append(
            f"iso-{iso.kind}_{iso.target}_nud{iso.decoder_coeff:g}_nue{iso.encoder_coeff:g}"
            + ("" if iso.get("reduction", "mean") == "mean" else f"_{iso.reduction}")
        )
    return "/".join(parts)


def make_logger(cfg: DictConfig, run_dir: Path, experiment: str, job_type: str = "train"):
    """TorchRL's CSV, wandb (offline unless configured) or TensorBoard logger under ``run_dir``.

    A wandb run carries ``group`` (:func:`run_group`: its seeds are one group on a dashboard),
    ``job_type``, tags (env, obs, agent, iso kind) and the full resolved config.
    """
    backend = cfg.logger.backend
    if backend not in LOGGERS:
        raise ValueError(f"Unknown logger {backend!r}. Valid loggers: {', '.join(LOGGERS)}.")
    log_dir = Path(run_dir) / "logs"
    if backend == "csv":
        from torchrl.record.loggers.csv import CSVLogger

        return CSVLogger(experiment, log_dir=str(log_dir))
    if backend == "tensorboard":
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        return TensorboardLogger(experiment, log_dir=str(log_dir))
    from torchrl.record.loggers.wandb import WandbLogger

    os.environ.setdefault("WANDB_SILENT", "true")
    group = run_group(cfg)
    return WandbLogger(
        experiment,
        offline=cfg.logger.mode != "online",
        save_dir=str(run_dir),
        project=cfg.logger.project,
        config=OmegaConf.to_container(cfg, resolve=True),
        group=group,
        job_type=job_type,
        tags=group.split("/"),
    )


def frozen(module: TensorDictModule) -> TensorDictModule:
    """``module`` in eval mode with gradients off (the decoder is fixed during RL)."""
    module.eval()
    for parameter in module.parameters():
        parameter.requires_grad_(False)
    return module
