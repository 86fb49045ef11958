"""Validated training configuration (``configs/train/*.yaml``).

A train YAML names the environment by path plus overrides, the PPO hyperparameters under their
stable-baselines3 names, the budget, the vectorisation and the logging/evaluation cadence::

    name: small
    agent: ppo                       # ppo, aco_ppo ((v, w) along the ACO path) or ppo_dwa
    env: configs/env/small_open.yaml
    env_overrides: {max_cycles: 200}
    total_timesteps: 300000          # agent-steps (one robot for one control step)
    seed: 0
    n_envs: 4                        # environment copies (each gives n_robots agent slots)
    num_cpus: 2                      # subprocesses that step them
    vec_backend: supersuit           # supersuit (default) or native (acodwa_env.vector_env batches)
    ppo: {learning_rate: 3.0e-4, n_steps: 256, batch_size: 512, ...}

Unknown keys anywhere raise :class:`acodwa_env.errors.ConfigError` naming the key.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from acodwa_env.config import FrozenConfig, load_model


class PolicyKwargs(FrozenConfig):
    """``policy_kwargs`` of SB3's ``MlpPolicy`` (the subset that is plain data)."""

    net_arch: list[int] = Field([64, 64], description="hidden layer sizes of policy and value")
    activation_fn: Literal["tanh", "relu"] = Field("tanh", description="hidden activation")
    log_std_init: float = Field(0.0, ge=-5, le=2, description="initial log std of the Gaussian")
    ortho_init: bool = Field(True, description="orthogonal initialisation")


class PPOParams(FrozenConfig):
    """PPO hyperparameters, named exactly as ``stable_baselines3.PPO`` names them."""

    learning_rate: float = Field(3e-4, gt=0, le=1, description="Adam step size")
    n_steps: int = Field(256, ge=8, description="steps per agent slot per rollout")
    batch_size: int = Field(512, ge=8, description="minibatch size, samples")
    n_epochs: int = Field(10, ge=1, le=100, description="optimisation passes per rollout")
    gamma: float = Field(0.99, gt=0, le=1, description="discount factor")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE lambda")
    clip_range: float = Field(0.2, gt=0, le=1, description="PPO ratio clip")
    clip_range_vf: float | None = Field(None, gt=0, description="value clip (None: off)")
    normalize_advantage: bool = Field(True, description="normalise advantages per minibatch")
    ent_coef: float = Field(0.0, ge=0, le=1, description="entropy bonus coefficient")
    vf_coef: float = Field(0.5, ge=0, le=10, description="value loss coefficient")
    max_grad_norm: float = Field(0.5, gt=0, description="gradient clip norm")
    use_sde: bool = Field(False, description="generalised state-dependent exploration")
    sde_sample_freq: int = Field(-1, ge=-1, description="gSDE noise resample period")
    target_kl: float | None = Field(None, gt=0, description="early stop on KL (None: off)")
    policy_kwargs: PolicyKwargs = Field(default_factory=PolicyKwargs)


class EvalSettings(FrozenConfig):
    """Periodic evaluation with the project's metrics (deterministic actions)."""

    every: int = Field(20_000, ge=1, description="agent-steps between evaluations")
    n_episodes: int = Field(10, ge=1, le=1000, description="episodes per evaluation")
    seed: int = Field(10_000, ge=0, description="seed of the first evaluation episode")


class CurriculumStage(FrozenConfig):
    """One curriculum stage: env overrides used until ``until_timesteps``."""

    until_timesteps: int = Field(ge=1, description="the stage ends at this agent-step count")
    env_overrides: dict[str, Any] = Field(
        default_factory=dict, description="dotted env overrides on top of the base env"
    )


class DWAWeightsSettings(FrozenConfig):
    """The ``ppo_dwa`` agent: PPO picks the (l, m, n) weights of an ACO + DWA policy."""

    planner: str = Field(
        "aco_dwa_fixed", description="baselines planner config whose DWA weights are learned"
    )
    planner_overrides: dict[str, Any] = Field(
        default_factory=dict, description="dotted overrides of the planner config"
    )
    temperature: float = Field(
        0.5, gt=0, le=10, description="softmax temperature mapping the 3 actions to weights"
    )
    prior: tuple[float, float, float] = Field(
        (0.45, 0.30, 0.25), description="(l, m, n) of the zero action (aco_dwa_fixed's weights)"
    )

    @model_validator(mode="after")
    def _check_prior(self) -> DWAWeightsSettings:
        if min(self.prior) <= 0:
            raise ValueError(f"dwa.prior weights must be > 0, got {self.prior}")
        return self


class PathSettings(FrozenConfig):
    """The ``aco_ppo`` agent: PPO drives (v, ω) along the robot's own ACO path."""

    planner: str = Field(
        "aco_dwa", description="baselines planner config whose global planner plans the path"
    )
    planner_overrides: dict[str, Any] = Field(
        default_factory=dict, description="dotted overrides of the planner config"
    )
    n_waypoints: int = Field(5, ge=1, le=32, description="waypoints ahead in the observation (K)")
    spacing: float = Field(1.0, gt=0, le=10, description="arc length between waypoints, m")
    path_reward: float = Field(1.0, ge=0, description="reward per metre of progress on the path")
    residual: bool = Field(
        False, description="the action corrects the tracker's command along the path"
    )
    base_planner: str = Field("aco", description="planner config of that tracker (residual)")


class TrainConfig(FrozenConfig):
    """A complete training run."""

    name: str = Field("run", description="run name (output folder default)")
    description: str = Field("", description="what the experiment is")
    agent: Literal["ppo", "ppo_dwa", "aco_ppo"] = Field(
        "ppo", description="what the policy acts on"
    )
    env: str = Field("configs/env/small_open.yaml", description="env config YAML path")
    env_overrides: dict[str, Any] = Field(default_factory=dict, description="dotted env overrides")
    curriculum: list[CurriculumStage] = Field(
        default_factory=list, description="optional stages; the last runs to total_timesteps"
    )
    total_timesteps: int = Field(100_000, ge=1, description="agent-steps to train")
    seed: int = Field(0, ge=0, description="seed of torch, the env copies and evaluation")
    n_envs: int = Field(4, ge=1, le=256, description="environment copies")
    num_cpus: int = Field(2, ge=0, le=64, description="subprocesses (0/1: in-process)")
    vec_backend: Literal["native", "supersuit"] = Field(
        "supersuit",
        description="supersuit: black death + Markov vector env per copy (the default; always "
        "used by ppo_dwa); native: acodwa_env.vector_env batches (agent ppo; 2.5x the "
        "throughput, learning per agent-step not yet shown equal, docs/rl.md)",
    )
    torch_threads: int = Field(1, ge=1, le=64, description="torch intra-op threads")
    device: Literal["cpu", "auto", "cuda"] = Field("cpu", description="torch device")
    output: str | None = Field(None, description="run folder (default runs/train/<name>)")
    checkpoint_every: int = Field(50_000, ge=1, description="agent-steps between checkpoints")
    progress_bar: bool = Field(True, description="tqdm progress bar")
    ppo: PPOParams = Field(default_factory=PPOParams)
    eval: EvalSettings = Field(default_factory=EvalSettings)
    dwa: DWAWeightsSettings = Field(default_factory=DWAWeightsSettings)
    path: PathSettings = Field(default_factory=PathSettings)

    @model_validator(mode="after")
    def _check(self) -> TrainConfig:
        last = 0
        for k, stage in enumerate(self.curriculum):
            if stage.until_timesteps <= last:
                raise ValueError(
                    f"curriculum.{k}.until_timesteps={stage.until_timesteps} must increase"
                )
            last = stage.until_timesteps
        return self

    @property
    def output_dir(self) -> Path:
        """The run folder."""
        return Path(self.output) if self.output else Path("runs") / "train" / self.name


def load_train_config(
    source: str | Path | Mapping[str, Any] | TrainConfig | None = None,
    overrides: Iterable[str] | Mapping[str, Any] | None = None,
) -> TrainConfig:
    """Loads and validates a training config.

    Args:
        source: a YAML path, a mapping, a config, or None for the defaults.
        overrides: dotted overrides (``["ppo.learning_rate=1e-4", "n_envs=2"]``).

    Returns:
        The frozen :class:`TrainConfig`.

    Raises:
        ConfigError: for a missing file, invalid YAML, an unknown key or an invalid value.
    """
    return load_model(
        TrainConfig, source, overrides, what="training configuration", file="training config"
    )
