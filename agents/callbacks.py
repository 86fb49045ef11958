"""Training-time callbacks: tqdm progress, periodic evaluation, checkpoints, best model.

The evaluation runs whole episodes of the *target* env (dict observations) through the
:class:`acodwa_env.policy.Policy` interface, exactly as the evaluation runner does, and computes
the project's metrics per robot-episode from the step infos: success (``reached_goal`` at least
once), collision events (``infos["collisions_<type>"]``, all types), executed path length up to
the arrival and turns (``acodwa_env.metrics``). Results go to TensorBoard (``eval/*``) and
to ``eval.csv`` in the run folder (the learning curve).
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from acodwa_env import metrics as _metrics
from acodwa_env.env import WarehouseEnv
from acodwa_env.errors import CheckpointError
from acodwa_env.geometry import path_length
from acodwa_env.policy import Policy, agent_seed
from acodwa_env.sim.contacts import KINDS

EVAL_FIELDS = (
    "timesteps", "wall_s", "episodes", "success_rate", "collisions_per_robot_episode",
    "path_length", "turns", "tasks_completed", "mean_return",
)  # fmt: skip


def _path_length(poses: np.ndarray) -> float:
    return path_length(poses)


def _turns(poses: np.ndarray) -> float:
    return float(_metrics.trajectory_turns(poses).turns)


def evaluate_episodes(
    make_policy: Callable[[], Policy],
    env_config: Any,
    seeds: Sequence[int],
) -> dict[str, float]:
    """Runs one episode per seed with one fresh policy per robot; returns the mean metrics.

    Args:
        make_policy: builds a fresh policy (one per robot per episode).
        env_config: the env config (its ``observation`` is forced to ``"dict"``).
        seeds: episode seeds.

    Returns:
        ``success_rate``, ``collisions_per_robot_episode``, ``path_length`` (successful
        robot-episodes, up to arrival), ``turns``, ``tasks_completed``, ``mean_return`` (per
        robot-episode) and ``episodes``.
    """
    env = WarehouseEnv(env_config, overrides=["observation=dict"])
    succ, coll, lengths, turns, tasks, returns = [], [], [], [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        agents = list(env.agents)
        pols = {a: make_policy() for a in agents}
        for i, a in enumerate(agents):
            pols[a].reset(env.episode_context(a), seed=agent_seed(int(seed), i))
        poses = {a: [np.asarray(env.episode_context(a).start)] for a in agents}
        arrived = dict.fromkeys(agents, -1)
        n_coll = dict.fromkeys(agents, 0)
        ret = dict.fromkeys(agents, 0.0)
        done_tasks = dict.fromkeys(agents, 0)
        while env.agents:
            acts = {a: pols[a].act(obs[a]) for a in env.agents}
            obs, rew, _, _, infos = env.step(acts)
            for a, inf in infos.items():
                poses[a].append(np.asarray(inf["pose"]))
                n_coll[a] += sum(int(inf[f"collisions_{k}"]) for k in KINDS)
                ret[a] += float(rew[a])
                done_tasks[a] = int(inf["tasks_completed"])
                if inf["reached_goal"] and arrived[a] < 0:
                    arrived[a] = len(poses[a])
        for a in agents:
            p = np.asarray(poses[a])
            ok = arrived[a] >= 0
            succ.append(ok)
            coll.append(n_coll[a])
            tasks.append(done_tasks[a])
            returns.append(ret[a])
            if ok:
                lengths.append(_path_length(p[: arrived[a]]))
                turns.append(_turns(p[: arrived[a]]))
    env.close()
    return {
        "episodes": len(seeds),
        "success_rate": float(np.mean(succ)),
        "collisions_per_robot_episode": float(np.mean(coll)),
        "path_length": float(np.mean(lengths)) if lengths else float("nan"),
        "turns": float(np.mean(turns)) if turns else float("nan"),
        "tasks_completed": float(np.mean(tasks)),
        "mean_return": float(np.mean(returns)),
    }


class TqdmCallback(BaseCallback):
    """A tqdm bar over agent-steps (continues from the resumed count)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar: tqdm | None = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", smoothing=0.1)

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.num_timesteps - self.bar.n)
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class RunState:
    """``state.json`` of a run folder: best evaluation so far and elapsed wall time."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / "state.json"
        try:
            data = json.loads(self.path.read_text()) if self.path.is_file() else {}
            if not isinstance(data, dict):
                raise TypeError(f"a JSON object is expected, got {type(data).__name__}")
            best = data.get("best")
            self.best: list[float] | None = None if best is None else [float(v) for v in best]
            self.wall_s: float = float(data.get("wall_s", 0.0))
            last = data.get("last_checkpoint")
            if last is not None and not isinstance(last, str):
                raise TypeError(f"last_checkpoint must be a path, got {last!r}")
            self.last_checkpoint: str | None = last
            self.timesteps: int = int(data.get("timesteps", 0))
        except (OSError, UnicodeDecodeError, ValueError, TypeError) as exc:
            raise CheckpointError(
                f"{self.path} is damaged ({type(exc).__name__}: {exc}); restore it, or pass "
                "--overwrite to start the run over"
            ) from None

    def save(self) -> None:
        """Writes the state atomically."""
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(
            json.dumps(
                {
                    "best": self.best,
                    "wall_s": self.wall_s,
                    "last_checkpoint": self.last_checkpoint,
                    "timesteps": self.timesteps,
                },
                indent=2,
            )
        )
        tmp.replace(self.path)


class CheckpointAndEvalCallback(BaseCallback):
    """Checkpoints every ``checkpoint_every`` steps, evaluates every ``eval_every`` steps.

    Args:
        folder: run folder (``checkpoints/``, ``best_model.zip``, ``eval.csv``, ``state.json``).
        state: the run state (best score, wall time).
        checkpoint_every: agent-steps between checkpoints.
        eval_every: agent-steps between evaluations.
        evaluate: called with the model, returns the metrics dict.
    """

    def __init__(
        self,
        folder: Path,
        state: RunState,
        checkpoint_every: int,
        eval_every: int,
        evaluate: Callable[[Any], dict[str, float]],
    ) -> None:
        super().__init__()
        self.folder = folder
        self.state = state
        self.checkpoint_every = checkpoint_every
        self.eval_every = eval_every
        self.evaluate = evaluate
        self._t0 = time.perf_counter()
        self._wall0 = state.wall_s
        (folder / "checkpoints").mkdir(parents=True, exist_ok=True)

    def _wall(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    def _on_training_start(self) -> None:
        self._next_ckpt = (self.num_timesteps // self.checkpoint_every + 1) * self.checkpoint_every
        self._next_eval = (self.num_timesteps // self.eval_every + 1) * self.eval_every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self._next_eval += self.eval_every * max(
                1, (self.num_timesteps - self._next_eval) // self.eval_every + 1
            )
            self.run_evaluation()
        if self.num_timesteps >= self._next_ckpt:
            self._next_ckpt += self.checkpoint_every * max(
                1, (self.num_timesteps - self._next_ckpt) // self.checkpoint_every + 1
            )
            self.save_checkpoint()
        return True

    def save_checkpoint(self) -> Path:
        """Saves ``checkpoints/ckpt_<steps>.zip`` and records it as the resume point."""
        steps = int(self.model.num_timesteps)
        path = self.folder / "checkpoints" / f"ckpt_{steps:09d}.zip"
        tmp = path.with_name(f".{path.stem}.tmp.zip")  # a kill mid-save leaves no half zip
        self.model.save(tmp)
        os.replace(tmp, path)
        self.state.last_checkpoint = str(path.relative_to(self.folder))
        self.state.timesteps = steps
        self.state.wall_s = self._wall()
        self.state.save()
        return path

    def run_evaluation(self) -> dict[str, float]:
        """Evaluates, logs to TensorBoard and eval.csv, and keeps the best model."""
        steps = int(self.model.num_timesteps)
        m = self.evaluate(self.model)
        for k, v in m.items():
            self.logger.record(f"eval/{k}", v)
        self.logger.dump(steps)
        row = {"timesteps": steps, "wall_s": round(self._wall(), 2)} | m
        path = self.folder / "eval.csv"
        new = not path.is_file()
        with path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=EVAL_FIELDS)
            if new:
                w.writeheader()
            w.writerow({k: row.get(k) for k in EVAL_FIELDS})
        score = [m["success_rate"], -m["collisions_per_robot_episode"], m["mean_return"]]
        if self.state.best is None or score > self.state.best:
            self.state.best = score
            self.model.save(self.folder / "best_model.zip")
            (self.folder / "best_model.json").write_text(json.dumps(row, indent=2))
        self.state.wall_s = self._wall()
        self.state.save()
        return m

    def _on_training_end(self) -> None:
        self.state.wall_s = self._wall()
        self.state.save()
