"""Stable-Baselines3 vector envs over :class:`acodwa_env.VectorWarehouse` (the native backend).

:class:`WarehouseVecEnv` is a thin adapter: SB3's ``VecEnv`` calls map onto the batched core,
whose slots (one per robot per copy) are SB3's envs. On a slot that finishes, SB3 gets
``done = True``, ``infos[slot]["terminal_observation"]`` (the last real observation) and
``infos[slot]["TimeLimit.truncated"]``; the finished
robot's slot then holds zero observations and rewards until its copy resets itself (the rule of
``docs/environment.md``). ``seed(s)`` seeds copy ``i`` with ``s + i`` at the next reset.

:class:`ProcessBatchVecEnv` runs the copies as a few batches in worker processes (one
:class:`~acodwa_env.VectorWarehouse` each) and concatenates their slots, so two cores step
two batches at once; its slots equal the in-process env's bit for bit.
"""

from __future__ import annotations

import multiprocessing as mp
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from acodwa_env.env.vector import VectorWarehouse, check_num_envs


def sb3_infos(
    terminated: np.ndarray,
    truncated: np.ndarray,
    info: dict[str, Any],
    bootstrap_truncated: bool = False,
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """SB3's ``dones`` and per-slot infos from the core's step flags and infos.

    ``TimeLimit.truncated`` (SB3's cue to bootstrap the value of a truncated episode) is the
    truncation flag with ``bootstrap_truncated``, else False: ``max_cycles`` then ends an
    episode as a terminal state, as the SuperSuit backend does; on ``small.yaml`` that learned
    faster per agent-step (``docs/rl.md``).
    """
    dones = terminated | truncated
    infos: list[dict[str, Any]] = (
        [dict(i) for i in info["agents"]] if "agents" in info else [{} for _ in dones]
    )
    if dones.any():
        final = info["final_obs"]
        for s in np.flatnonzero(dones):
            infos[s]["terminal_observation"] = final[s]
            infos[s]["TimeLimit.truncated"] = bool(
                bootstrap_truncated and truncated[s] and not terminated[s]
            )
    return dones, infos


class WarehouseVecEnv(VecEnv):
    """The warehouse vector env as an SB3 ``VecEnv`` (one process).

    Args:
        num_envs: warehouse copies (SB3's ``num_envs`` is the slot count, copies x robots).
        config: the copies' env config (as for :func:`acodwa_env.parallel_env`).
        bootstrap_truncated: let PPO bootstrap ``max_cycles`` truncations (:func:`sb3_infos`).
        **kwargs: config overrides, or ``infos="full"`` for per-slot infos.
    """

    def __init__(
        self, num_envs: int, config: Any = None, bootstrap_truncated: bool = False, **kwargs: Any
    ) -> None:
        self.core = VectorWarehouse(num_envs, config, **kwargs)
        self.bootstrap_truncated = bootstrap_truncated
        super().__init__(
            self.core.num_envs, self.core.single_observation_space, self.core.single_action_space
        )
        self._actions: np.ndarray | None = None
        self.render_mode = None

    def _copy_seeds(self) -> int | None:
        seed = self._seeds[0]
        self._reset_seeds()
        return seed

    def reset(self) -> Any:
        """Resets every copy (with the seed of the last :meth:`seed` call, if any)."""
        obs, _ = self.core.reset(seed=self._copy_seeds())
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Stores the (num_envs, 2) actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Steps every copy; finished copies reset themselves."""
        obs, rew, term, trunc, info = self.core.step(self._actions)
        dones, infos = sb3_infos(term, trunc, info, self.bootstrap_truncated)
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        """Closes the copies."""
        self.core.close()

    def _copies(self, indices: VecEnvIndices) -> list[Any]:
        n = self.core.n_robots
        return [self.core.envs[s // n] for s in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the copy (``WarehouseEnv``) of each slot."""
        return [getattr(env, attr_name) for env in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets an attribute on the copy of each slot."""
        for env in self._copies(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Calls a method of the copy of each slot."""
        return [getattr(env, method_name)(*method_args, **kwargs) for env in self._copies(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """The copies are never wrapped (no Gymnasium wrappers inside the batch)."""
        return [False for _ in self._get_indices(indices)]


def _worker(pipe: Connection, num_envs: int, config: Any, kwargs: dict[str, Any]) -> None:
    core = VectorWarehouse(num_envs, config, **kwargs)
    n = core.n_robots
    while True:
        cmd, arg = pipe.recv()
        if cmd == "step":
            pipe.send(core.step(arg))
        elif cmd == "reset":
            pipe.send(core.reset(seed=arg)[0])
        elif cmd == "call":
            kind, name, slots, args, kw = arg
            envs = [core.envs[s // n] for s in slots]
            if kind == "get":
                pipe.send([getattr(e, name) for e in envs])
            elif kind == "set":
                for e in envs:
                    setattr(e, name, args)
                pipe.send([None] * len(envs))
            else:
                pipe.send([getattr(e, name)(*args, **kw) for e in envs])
        elif cmd == "close":
            core.close()
            pipe.send(None)
            return


class ProcessBatchVecEnv(VecEnv):
    """Copies split into batches, each a :class:`~acodwa_env.VectorWarehouse` in a process.

    Args:
        num_envs: warehouse copies in all.
        config: the env config.
        processes: worker processes (batches); copies are split as evenly as possible, in order,
            so slot ``s`` is the same robot of the same copy as in :class:`WarehouseVecEnv`.
        bootstrap_truncated: let PPO bootstrap ``max_cycles`` truncations (:func:`sb3_infos`).
        **kwargs: config overrides.
    """

    def __init__(
        self,
        num_envs: int,
        config: Any,
        processes: int,
        bootstrap_truncated: bool = False,
        **kwargs: Any,
    ) -> None:
        self.bootstrap_truncated = bootstrap_truncated
        k = check_num_envs(num_envs)
        p = max(1, min(int(processes), k))
        probe = VectorWarehouse(1, config, **kwargs)
        n = probe.n_robots
        sizes = [k // p + (1 if w < k % p else 0) for w in range(p)]
        self._first_copy = list(np.cumsum([0, *sizes[:-1]]))
        self._slots = [size * n for size in sizes]
        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx: Any = mp.get_context(method)
        self._pipes: list[Connection] = []
        self._procs = []
        for size in sizes:
            here, there = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(there, size, config, kwargs), daemon=True)
            proc.start()
            there.close()
            self._pipes.append(here)
            self._procs.append(proc)
        self._n = n
        self._closed = False
        super().__init__(k * n, probe.single_observation_space, probe.single_action_space)
        self.render_mode = None

    def reset(self) -> Any:
        """Resets every copy; with :meth:`seed` ``s``, copy ``i`` (over all batches) gets s + i."""
        seed = self._seeds[0]
        self._reset_seeds()
        self._reset_options()
        for pipe, first in zip(self._pipes, self._first_copy, strict=True):
            pipe.send(("reset", None if seed is None else int(seed) + int(first)))
        return np.concatenate([pipe.recv() for pipe in self._pipes])

    def step_async(self, actions: np.ndarray) -> None:
        """Sends each batch its rows of the actions."""
        start = 0
        for pipe, size in zip(self._pipes, self._slots, strict=True):
            pipe.send(("step", np.asarray(actions[start : start + size])))
            start += size

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Collects the batches' steps, in slot order."""
        parts = [pipe.recv() for pipe in self._pipes]
        obs = np.concatenate([p[0] for p in parts])
        rew = np.concatenate([p[1] for p in parts]).astype(np.float32)
        dones = []
        infos: list[dict[str, Any]] = []
        for _, _, term, trunc, info in parts:
            d, i = sb3_infos(term, trunc, info, self.bootstrap_truncated)
            dones.append(d)
            infos.extend(i)
        return obs, rew, np.concatenate(dones), infos

    def close(self) -> None:
        """Stops the workers."""
        if self._closed:
            return
        for pipe in self._pipes:
            pipe.send(("close", None))
            pipe.recv()
        for proc in self._procs:
            proc.join(timeout=10)
        self._closed = True

    def _call(self, kind: str, name: str, indices: VecEnvIndices, args: Any, kw: Any) -> list:
        by_worker: dict[int, list[int]] = {}
        bounds = np.cumsum(self._slots)
        for s in self._get_indices(indices):
            w = int(np.searchsorted(bounds, s, side="right"))
            by_worker.setdefault(w, []).append(s - (int(bounds[w - 1]) if w else 0))
        out: list[Any] = []
        for w, slots in by_worker.items():
            self._pipes[w].send(("call", (kind, name, slots, args, kw)))
        for w in by_worker:
            out.extend(self._pipes[w].recv())
        return out

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the copy of each slot (fetched from its worker)."""
        return self._call("get", attr_name, indices, None, {})

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets an attribute on the copy of each slot."""
        self._call("set", attr_name, indices, value, {})

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Calls a method of the copy of each slot, in its worker."""
        return self._call("method", method_name, indices, method_args, kwargs)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """The copies are never wrapped."""
        return [False for _ in self._get_indices(indices)]


def make_native_vec_env(
    num_envs: int, config: Any, seed: int | None, processes: int = 1, **kwargs: Any
) -> VecEnv:
    """The native SB3 vector env: in-process, or ``processes`` batches in worker processes.

    Args:
        num_envs: warehouse copies.
        config: the env config.
        seed: seeds copy ``i`` with ``seed + i`` at the first reset (None: fresh entropy).
        processes: 1 (one process) or more (batches in worker processes).
        **kwargs: config overrides.

    Returns:
        The VecEnv, seeded for its first reset.
    """
    venv: VecEnv
    if processes <= 1:
        venv = WarehouseVecEnv(num_envs, config, **kwargs)
    else:
        venv = ProcessBatchVecEnv(num_envs, config, processes, **kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv


__all__ = ["ProcessBatchVecEnv", "WarehouseVecEnv", "make_native_vec_env", "sb3_infos"]
