"""Parameter-shared PPO over all robots: ``python -m agents.train configs/train/small.yaml``.

One SB3 ``PPO`` actor-critic acts for every robot (each robot of each env copy is one slot of
the vector env). ``vec_backend: native`` (opt-in): the copies run as
:func:`acodwa_env.vector_env` batches, one per process (``num_cpus``), through the SB3 adapter
of ``agents.vec_env`` (a finished robot reports ``done`` and holds a zero slot until its copy
resets). ``vec_backend: supersuit`` (the default, ``docs/rl.md``): SuperSuit's ``black_death_v3``
(finished robots keep a zero observation and zero reward until the episode ends), then
``pettingzoo_env_to_vec_env_v1``
(one slot per robot), then SuperSuit's process-parallel concatenation (``concat_vec_envs_v1``'s
machinery, ``num_cpus`` subprocesses) wrapped for SB3. Each env copy gets its own seed at its
first reset (``docs/rl.md``).

Outputs in the run folder (``runs/train/<name>`` or ``--output``): ``config.yaml`` (the resolved
config), ``checkpoints/ckpt_<steps>.zip`` (every ``checkpoint_every``), ``final_model.zip``,
``best_model.zip`` (best evaluation: success rate, then fewer collisions), ``eval.csv`` (the
learning curve), ``logs/session_<k>/`` (SB3 ``progress.csv`` and TensorBoard events),
``state.json`` (resume point, best score, wall time).

``--resume`` continues from the last intact checkpoint with its timestep count, curriculum
stage and best score (``agents.resume``: what may change on resume, damaged checkpoints, the
learning curve). On a finished run it says so and exits 0; raise ``total_timesteps`` to extend.
"""

from __future__ import annotations

import argparse
import functools
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.errors import AcodwaError, ConfigError
from agents.config import TrainConfig, load_train_config

TRAIN_DIR = Path(__file__).resolve().parent.parent / "configs" / "train"


# ---------------------------------------------------------------------------- environments
def env_config(cfg: TrainConfig, stage_overrides: dict[str, Any] | None = None) -> EnvConfig:
    """The env config of a stage: the env file + ``env_overrides`` + the stage's overrides."""
    cfg_env = load_config(cfg.env, cfg.env_overrides or None)
    if stage_overrides:
        cfg_env = load_config(cfg_env, stage_overrides)
    return load_config(cfg_env, {"observation": "flat" if cfg.agent == "ppo" else "dict"})


class _FirstResetSeed:
    """Seeds the first reset of a parallel env; later resets continue its own sequence."""

    def __new__(cls, env: Any, seed: int) -> Any:
        from pettingzoo.utils.wrappers import BaseParallelWrapper

        class FirstResetSeed(BaseParallelWrapper):
            def __init__(self, env: Any, seed: int) -> None:
                super().__init__(env)
                self._first_seed: int | None = seed

            def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
                if seed is None and self._first_seed is not None:
                    seed = self._first_seed
                self._first_seed = None
                return self.env.reset(seed=seed, options=options)

        return FirstResetSeed(env, seed)


def make_markov_env(config: dict[str, Any], agent: str, extra: dict[str, Any], seed: int) -> Any:
    """One env copy as a SuperSuit Markov vector env (one slot per robot); picklable factory.

    ``extra`` holds the agent's own settings (``dwa`` for ppo_dwa, ``path`` for aco_ppo).
    """
    import supersuit as ss

    from acodwa_env.env import WarehouseEnv

    if agent == "ppo":
        env: Any = WarehouseEnv(config)
    elif agent == "aco_ppo":
        from agents.path_env import PathFollowEnv

        env = PathFollowEnv(config, **extra, cache=True)
    else:
        from agents.weights_env import DWAWeightsEnv

        env = DWAWeightsEnv(config, **extra)
    env = ss.black_death_v3(_FirstResetSeed(env, seed))
    return ss.pettingzoo_env_to_vec_env_v1(env)


def make_vec_env(cfg: TrainConfig, config: EnvConfig, seed: int) -> Any:
    """The SB3 vector env: n_envs copies x n_robots slots, stepped by num_cpus processes.

    ``vec_backend: native`` (agent ``ppo``): :class:`acodwa_env.VectorWarehouse` batches, one
    per process (``agents.vec_env``), copy ``i`` seeded ``s + i`` with ``s`` drawn from
    ``SeedSequence([seed, 7])``. ``supersuit`` (and always for ``ppo_dwa``): one SuperSuit Markov
    vector env per copy (:func:`make_supersuit_vec_env`).
    """
    from stable_baselines3.common.vec_env import VecMonitor

    if cfg.vec_backend == "supersuit" or cfg.agent != "ppo":
        return make_supersuit_vec_env(cfg, config, seed)
    from agents.vec_env import make_native_vec_env

    base = int(np.random.SeedSequence([seed, 7]).generate_state(1)[0]) % (2**31)
    processes = max(1, min(cfg.num_cpus, cfg.n_envs))
    return VecMonitor(make_native_vec_env(cfg.n_envs, config.model_dump(), base, processes))


def make_supersuit_vec_env(cfg: TrainConfig, config: EnvConfig, seed: int) -> Any:
    """The SuperSuit vector env: black death + Markov vector env per copy, num_cpus processes."""
    from stable_baselines3.common.vec_env import VecMonitor
    from supersuit.vector.constructors import MakeCPUAsyncConstructor
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    data = config.model_dump()
    extra = (cfg.path if cfg.agent == "aco_ppo" else cfg.dwa).model_dump()
    seeds = np.random.SeedSequence([seed, 7]).generate_state(cfg.n_envs)
    fns = [
        functools.partial(make_markov_env, data, cfg.agent, extra, int(s) % (2**31)) for s in seeds
    ]
    probe = fns[0]()
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()
    num_cpus = min(cfg.num_cpus, cfg.n_envs)
    venv = MakeCPUAsyncConstructor(num_cpus)(fns, obs_space, act_space)

    class SeededSB3VecEnv(SB3VecEnvWrapper):
        """SuperSuit's SB3 wrapper; env copies are seeded at construction, so seed() is a no-op."""

        def seed(self, seed: int | None = None) -> list[None]:
            return [None] * self.num_envs

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            if attr_name == "render_mode":  # SuperSuit's process vector env has none
                return [None] * self.num_envs
            return super().get_attr(attr_name, indices)

    return VecMonitor(SeededSB3VecEnv(venv))


def stages(cfg: TrainConfig) -> list[tuple[int, dict[str, Any]]]:
    """(until_timesteps, env overrides) per stage, cut at ``total_timesteps``.

    After the last curriculum stage the plain env runs to ``total_timesteps``; a budget that
    ends inside a stage ends the run in that stage.
    """
    out: list[tuple[int, dict[str, Any]]] = []
    for s in cfg.curriculum:
        if s.until_timesteps >= cfg.total_timesteps:
            return [*out, (cfg.total_timesteps, s.env_overrides)]
        out.append((s.until_timesteps, s.env_overrides))
    return [*out, (cfg.total_timesteps, {})]


# ---------------------------------------------------------------------------- model
def checkpoint_metadata(cfg: TrainConfig, config: EnvConfig) -> dict[str, Any]:
    """The ``acodwa`` metadata saved inside every checkpoint (checked by agents.ppo)."""
    from agents.path_following import n_features
    from agents.ppo import observation_metadata
    from agents.weights_env import N_FEATURES

    aco_ppo = n_features(cfg.path.n_waypoints, cfg.path.residual)
    extra = {"ppo": 0, "ppo_dwa": N_FEATURES, "aco_ppo": aco_ppo}
    meta = observation_metadata(config, extra[cfg.agent])
    meta |= {"kind": cfg.agent, "train_name": cfg.name}
    if cfg.agent == "ppo_dwa":
        meta["dwa"] = cfg.dwa.model_dump()
    if cfg.agent == "aco_ppo":
        meta["path"] = cfg.path.model_dump()
    return meta


def new_model(cfg: TrainConfig, venv: Any, meta: dict[str, Any]) -> Any:
    """A fresh SB3 PPO with the config's hyperparameters."""
    import torch
    from stable_baselines3 import PPO

    p = cfg.ppo.model_dump()
    kw = p.pop("policy_kwargs")
    kw["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[kw["activation_fn"]]
    kw["net_arch"] = {"pi": list(kw["net_arch"]), "vf": list(kw["net_arch"])}
    model = PPO("MlpPolicy", venv, policy_kwargs=kw, seed=cfg.seed, device=cfg.device, **p)
    model.acodwa = meta  # type: ignore[attr-defined]  # saved with the zip (public attribute)
    return model


def make_evaluator(cfg: TrainConfig, target: EnvConfig) -> Any:
    """A function model -> metrics over ``eval.n_episodes`` fixed seeds of the target env."""
    from agents.callbacks import evaluate_episodes
    from agents.ppo import ACOPPOPolicy, PPODWAPolicy, PPOPolicy

    cls = {"ppo": PPOPolicy, "ppo_dwa": PPODWAPolicy, "aco_ppo": ACOPPOPolicy}[cfg.agent]
    seeds = [cfg.eval.seed + k for k in range(cfg.eval.n_episodes)]

    kw: dict[str, Any] = {"cache": True} if cfg.agent == "aco_ppo" else {}  # plans: see docs

    def evaluate(model: Any) -> dict[str, float]:
        return evaluate_episodes(lambda: cls(model=model, **kw), target, seeds)

    return evaluate


# ---------------------------------------------------------------------------- run
def _prepare_folder(cfg: TrainConfig, resume: bool, overwrite: bool) -> Path:
    out = cfg.output_dir
    ckpts = out / "checkpoints"
    if resume:
        if not (out / "state.json").is_file():
            raise ConfigError(f"--resume: {out} has no state.json; train without --resume first")
        return out
    if ckpts.is_dir() and any(ckpts.iterdir()):
        if not overwrite:
            raise ConfigError(
                f"{out} already holds checkpoints; pass --resume to continue or --overwrite"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def train(
    cfg: TrainConfig, *, resume: bool = False, overwrite: bool = False, allow_ppo: bool = False
) -> Path:
    """Trains (or resumes) a run; returns the run folder.

    Args:
        cfg: the validated config.
        resume: continue from the last intact checkpoint of ``cfg.output_dir``.
        overwrite: delete an earlier run in the folder.
        allow_ppo: on resume, apply PPO hyper-parameters that differ from the run's.

    Returns:
        The run folder.

    Raises:
        ConfigError: a resume that changes the run (the changed keys are named).
        CheckpointError: a damaged ``state.json``, or no checkpoint that loads.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from agents.callbacks import CheckpointAndEvalCallback, RunState, TqdmCallback
    from agents.resume import (
        check_resume_changes,
        checkpoints_newest_first,
        load_latest_intact,
        trim_learning_curve,
    )

    torch.set_num_threads(cfg.torch_threads)
    out = _prepare_folder(cfg, resume, overwrite)
    state = RunState(out)
    changes: dict[str, Any] = {}
    if resume:
        saved = load_train_config(out / "config.yaml")
        changes = check_resume_changes(saved.model_dump(), cfg.model_dump(), allow_ppo=allow_ppo)
        if state.timesteps >= cfg.total_timesteps and (out / "final_model.zip").is_file():
            print(
                f"{out} is finished: trained to {state.timesteps} steps, total_timesteps is "
                f"{cfg.total_timesteps}; nothing to do (raise total_timesteps to extend it)"
            )
            return out
    target = env_config(cfg)
    meta = checkpoint_metadata(cfg, target)
    model = None
    if resume and not checkpoints_newest_first(out, None):  # killed before the first one
        trim_learning_curve(out, 0)
        print(f"resuming {out}: no checkpoint saved yet, training from 0 steps")
    elif resume:
        model, ckpt = load_latest_intact(
            out, state.last_checkpoint, lambda p: PPO.load(str(p), device=cfg.device, **changes)
        )
        model.acodwa = meta
        steps = int(model.num_timesteps)
        if ckpt != out / str(state.last_checkpoint) or steps != state.timesteps:
            state.last_checkpoint, state.timesteps = str(ckpt.relative_to(out)), steps
            state.save()
        dropped = trim_learning_curve(out, steps)
        print(
            f"resuming {out} from {ckpt.name} at {steps} steps, training to "
            f"{cfg.total_timesteps}"
            + (f"; dropped {dropped} learning-curve rows after {steps}" if dropped else "")
            + (f"; new PPO values {changes}" if changes else "")
        )
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.model_dump(), sort_keys=False))
    session = len(list((out / "logs").glob("session_*"))) if (out / "logs").is_dir() else 0
    logger = configure(str(out / "logs" / f"session_{session}"), ["csv", "tensorboard"])
    cb = CheckpointAndEvalCallback(
        out, state, cfg.checkpoint_every, cfg.eval.every, make_evaluator(cfg, target)
    )
    callbacks: list[Any] = [cb]
    if cfg.progress_bar:
        callbacks.append(TqdmCallback(cfg.total_timesteps))
    t0 = time.perf_counter()
    for k, (until, overrides) in enumerate(stages(cfg)):
        done = 0 if model is None else int(model.num_timesteps)
        if done >= until:
            continue
        seed = int(np.random.SeedSequence([cfg.seed, k, done]).generate_state(1)[0])
        venv = make_vec_env(cfg, env_config(cfg, overrides), seed)
        if model is None:
            model = new_model(cfg, venv, meta)
        else:
            model.set_env(venv)
        model.set_logger(logger)
        try:
            model.learn(until - done, callback=callbacks, reset_num_timesteps=False)
        finally:
            venv.close()
    if model is not None:
        if getattr(cb, "model", None) is None:  # no stage left to learn: killed at the end
            model.set_logger(logger)
            cb.init_callback(model)
        cb.save_checkpoint()
        model.save(out / "final_model.zip")
        if not (out / "best_model.zip").is_file():
            cb.run_evaluation()
    print(f"trained to {state.timesteps} steps in {time.perf_counter() - t0:.0f} s -> {out}")
    return out


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(prog="acodwa-train", description=__doc__.split("\n\n")[0])
    p.add_argument("config", help="train YAML (configs/train/<name>.yaml) or a name")
    p.add_argument("overrides", nargs="*", help="dotted overrides, e.g. ppo.learning_rate=1e-4")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier run")
    p.add_argument(
        "--allow-changed-ppo",
        action="store_true",
        help="with --resume: continue with PPO hyper-parameters that differ from the run's",
    )
    p.add_argument("--output", help="run folder (default runs/train/<name>)")
    p.add_argument("--total-timesteps", type=int, help="agent-steps to train (total)")
    p.add_argument("--seed", type=int, help="seed")
    return p


def resolve_config(args: argparse.Namespace) -> TrainConfig:
    """The config file (by path or name under configs/train/) with the CLI overrides."""
    path = Path(args.config)
    if not path.suffix and not path.exists():
        path = TRAIN_DIR / f"{args.config}.yaml"
    extra = list(args.overrides)
    if args.output:
        extra.append(f"output={args.output}")
    if args.total_timesteps is not None:
        extra.append(f"total_timesteps={args.total_timesteps}")
    if args.seed is not None:
        extra.append(f"seed={args.seed}")
    return load_train_config(path, extra)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``acodwa-train``; exit status 2 on a configuration error."""
    args = build_parser().parse_intermixed_args(argv)
    try:
        cfg = resolve_config(args)
        train(cfg, resume=args.resume, overwrite=args.overwrite, allow_ppo=args.allow_changed_ppo)
    except AcodwaError as exc:
        print(f"acodwa-train: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
