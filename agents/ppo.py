"""Trained PPO checkpoints as :class:`acodwa_env.policy.Policy` objects.

``PPOPolicy(checkpoint=path)`` acts with a parameter-shared SB3 PPO actor on ONE agent's dict
observation: it flattens the observation exactly as the env's ``observation="flat"`` mode does
(the env's own :class:`~acodwa_env.env.observations.ObservationBuilder`, rebuilt from the
:class:`~acodwa_env.policy.EpisodeContext`) and returns the deterministic action. In an
evaluation experiment it is ``"ppo:<checkpoint>"``.

``ACOPPOPolicy(checkpoint=path)`` (``aco_ppo``) drives along the robot's own ACO path
(``agents.path_following``): the actor sees the flat observation, the next K waypoints of the
plan and the progress along it. In an experiment: ``"aco_ppo:<checkpoint>"`` or the planner
name ``aco_ppo`` (``configs/planners/aco_ppo.yaml``, the shipped checkpoint).

``PPODWAPolicy(checkpoint=path)`` is the learned counterpart of the paper's pheromone-adapted
DWA weights: an ACO + DWA navigation policy whose (l, m, n) the actor sets every step
(``agents.weights_env``). In an experiment: ``{spec: "agents.ppo:PPODWAPolicy", params:
{checkpoint: <path>}}``.

Security: an SB3 checkpoint is a zip holding pickled Python objects; loading it can run code.
Treat checkpoints like code and load only files you trust, from paths you give.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import acodwa_env
from acodwa_env.config import EnvConfig
from acodwa_env.env.observations import ObservationFlattener
from acodwa_env.errors import CheckpointError, ConfigError
from acodwa_env.kinematics import decode_action, encode_action
from acodwa_env.policy import EpisodeContext
from agents.path_following import PathFollower, n_features
from agents.residual import StallHandover, TrackerBase, combine, make_shield
from agents.weights_env import WeightedNavigation
from baselines.local_controllers.scan import process_scan

#: Version of the flat observation layout (see acodwa_env.env.observations). Checked on load.
FLAT_LAYOUT = "lidar/range,goal/diag,v/v_max,w/w_max,cos,sin,x,y"
METADATA_KEY = "acodwa"
#: The policy class (and spec scheme) of each checkpoint kind, for the wrong-kind message.
POLICY_OF_KIND = {
    "ppo": "PPOPolicy (ppo:)",
    "ppo_dwa": "PPODWAPolicy (ppo_dwa)",
    "aco_ppo": "ACOPPOPolicy (aco_ppo:)",
}


def observation_metadata(config: EnvConfig, extra_features: int = 0) -> dict[str, Any]:
    """What a checkpoint's observation depends on (stored in the zip, checked on load).

    Args:
        config: the env configuration the model is trained on.
        extra_features: features appended after the flat observation (``ppo_dwa``).

    Returns:
        A JSON-serialisable dict.
    """
    r = config.robot
    return {
        "env_version": acodwa_env.__version__,
        "flat_layout": FLAT_LAYOUT,
        "obs_dim": config.lidar.n_rays + 8 + extra_features,
        "n_rays": config.lidar.n_rays,
        "lidar_range": config.lidar.range,
        "lidar_fov": config.lidar.fov,
        "v_min": r.v_min,
        "v_max": r.v_max,
        "w_max": r.w_max,
        "layout": config.layout,
    }


#: Loaded models by (path, mtime, size, device): one robot's policy per robot and episode
#: loads the same zip; acting does not change the model, so they share it (checks still run).
_LOADED: dict[tuple[str, int, int, str], Any] = {}


def load_model(checkpoint: str | Path, *, kind: str, device: str = "cpu") -> Any:
    """Loads an SB3 PPO zip written by ``agents.train`` and checks its metadata.

    Args:
        checkpoint: path of the ``.zip``.
        kind: ``"ppo"``, ``"ppo_dwa"`` or ``"aco_ppo"``: the agent the checkpoint must hold.
        device: torch device.

    Returns:
        The ``stable_baselines3.PPO`` model (with ``model.acodwa`` metadata).

    Raises:
        CheckpointError: missing, unreadable, corrupted, not from ``agents.train``, of the other
            agent kind, or written by another env version.
    """
    path = Path(checkpoint)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist (give a .zip path)")
    from stable_baselines3 import PPO

    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, device)
    try:
        model = _LOADED.get(key) or PPO.load(str(path), device=device)
    except Exception as exc:  # SB3 raises zipfile/pickle/torch/KeyError on damaged files
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupted or not an SB3 PPO zip "
            f"({type(exc).__name__}: {exc})"
        ) from None
    meta = getattr(model, METADATA_KEY, None)
    if not isinstance(meta, dict) or "obs_dim" not in meta:
        raise CheckpointError(
            f"checkpoint {str(path)!r} has no acodwa metadata; use a zip written by agents.train"
        )
    if meta.get("kind", "ppo") != kind:
        raise CheckpointError(
            f"checkpoint {str(path)!r} holds a {meta.get('kind')!r} agent, not {kind!r}; use "
            f"{POLICY_OF_KIND.get(str(meta.get('kind')), 'PPOPolicy (ppo:)')}"
        )
    if meta.get("env_version") != acodwa_env.__version__ or meta.get("flat_layout") != FLAT_LAYOUT:
        raise CheckpointError(
            f"checkpoint {str(path)!r} was trained on acodwa_env {meta.get('env_version')} "
            f"(observation layout {meta.get('flat_layout')!r}); this is acodwa_env "
            f"{acodwa_env.__version__} ({FLAT_LAYOUT!r}): retrain with agents.train"
        )
    shape = tuple(model.observation_space.shape or ())
    if shape != (meta["obs_dim"],):
        raise CheckpointError(
            f"checkpoint {str(path)!r}: network input {shape} disagrees with its metadata "
            f"obs_dim={meta['obs_dim']}"
        )
    if len(_LOADED) >= 8:
        _LOADED.clear()
    _LOADED[key] = model
    return model


def check_context(meta: Mapping[str, Any], context: EpisodeContext, source: str) -> None:
    """Raises CheckpointError when the episode's sensors or drive differ from training.

    Args:
        meta: the checkpoint metadata.
        context: the episode context.
        source: checkpoint name for the message.
    """
    lid, rob = context.lidar, context.robot
    now = {
        "n_rays": lid.n_rays, "lidar_range": lid.range, "lidar_fov": lid.fov,
        "v_min": rob.v_min, "v_max": rob.v_max, "w_max": rob.w_max,
    }  # fmt: skip
    config_key = {"n_rays": "lidar.n_rays", "lidar_range": "lidar.range", "lidar_fov": "lidar.fov"}
    bad = [
        f"{config_key.get(k, 'robot.' + k)}: checkpoint {meta[k]}, env {v}"
        for k, v in now.items()
        if k in meta and not math.isclose(float(meta[k]), float(v), rel_tol=1e-6)
    ]
    if bad:
        raise CheckpointError(
            f"checkpoint {source} does not match this env's observation space ("
            + "; ".join(bad)
            + "); evaluate it on the env it was trained on or retrain"
        )
    if meta.get("layout") not in (None, context.layout.name):
        warnings.warn(
            f"checkpoint {source} was trained on layout {meta.get('layout')!r}, evaluated on "
            f"{context.layout.name!r}: pose and goal normalisation differ",
            stacklevel=3,
        )


def predict(model: Any, obs: NDArray[np.float32], deterministic: bool = True) -> NDArray[Any]:
    """``model.predict(obs, deterministic)`` for one observation, without its per-call overhead.

    For the deterministic action of a Gaussian actor-critic policy on a Box action space (every
    PPO checkpoint of this project) it runs the same torch operations as SB3's
    ``BasePolicy.predict`` -- features, actor network, action net (the distribution's mode is
    its mean), the clip to the action space -- and skips the rest (training-mode switch,
    observation checks, the distribution object): the same action bit for bit, about 4x less
    time (``tests/test_ppo.py``). Anything else goes through ``model.predict``.
    """
    # torch and SB3 load only where a model is used
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

    policy = model.policy
    fast = (
        deterministic
        and isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and not policy.squash_output
        and isinstance(model.action_space, spaces.Box)
        and isinstance(obs, np.ndarray)
        and obs.shape == policy.observation_space.shape
    )
    if not fast:
        action, _ = model.predict(obs, deterministic=deterministic)
        return np.asarray(action)
    with torch.no_grad():  # BasePolicy.predict -> ActorCriticPolicy.get_distribution -> mode()
        t = torch.as_tensor(obs, device=policy.device).reshape((1, *obs.shape))
        features = BasePolicy.extract_features(policy, t, policy.pi_features_extractor)
        mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
    actions = mean.cpu().numpy().reshape((-1, *model.action_space.shape))
    actions = np.clip(actions, model.action_space.low, model.action_space.high)
    return actions.squeeze(axis=0)


class PPOPolicy:
    """A trained PPO actor for one robot (implements :class:`acodwa_env.policy.Policy`).

    Args:
        checkpoint: path of a zip written by ``agents.train`` (trusted: it holds pickles).
        deterministic: act with the mean action (default) or sample.
        device: torch device.
        model: an in-memory SB3 model with ``acodwa`` metadata instead of a checkpoint
            (used by the training-time evaluation).
    """

    kind = "ppo"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        *,
        deterministic: bool = True,
        device: str = "cpu",
        model: Any = None,
    ) -> None:
        if model is None:
            if checkpoint is None:
                raise CheckpointError("PPOPolicy needs checkpoint=<path of a .zip>")
            model = load_model(checkpoint, kind=self.kind, device=device)
        self.model = model
        self.meta: dict[str, Any] = dict(getattr(model, METADATA_KEY))
        self.source = repr(str(checkpoint)) if checkpoint is not None else "<in-memory model>"
        self.deterministic = deterministic
        self.flatten: ObservationFlattener | None = None
        self.context: EpisodeContext | None = None

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Checks the episode's observation space against the checkpoint and clears state.

        Raises:
            CheckpointError: if the lidar or drive specs differ from the training env.
        """
        check_context(self.meta, context, self.source)
        self.context = context
        self.flatten = ObservationFlattener(context)

    def _observation(self, observation: Any) -> NDArray[np.float32]:
        if self.flatten is None:
            raise RuntimeError("call reset(context, seed=...) before act()")
        return self.flatten(observation)

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """The action in [-1, 1]² for one agent's dict (or flat) observation."""
        action = predict(self.model, self._observation(observation), self.deterministic)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


class PPODWAPolicy(PPOPolicy):
    """ACO + DWA whose (l, m, n) weights a trained PPO actor picks every step (``ppo_dwa``).

    Args:
        checkpoint: path of a ``ppo_dwa`` zip written by ``agents.train``.
        planner_overrides: dotted overrides on top of the planner config stored in the
            checkpoint (e.g. ``{"global_planner.params.n_iterations": 800}``).
        deterministic: mean action (default) or sample.
        device: torch device.
        model: an in-memory model instead of a checkpoint.
    """

    kind = "ppo_dwa"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        *,
        planner_overrides: Mapping[str, Any] | None = None,
        deterministic: bool = True,
        device: str = "cpu",
        model: Any = None,
    ) -> None:
        super().__init__(checkpoint, deterministic=deterministic, device=device, model=model)
        dwa = self.meta.get("dwa", {})
        over = dict(dwa.get("planner_overrides", {})) | dict(planner_overrides or {})
        self.nav = WeightedNavigation(
            dwa.get("planner", "aco_dwa_fixed"),
            over,
            float(dwa.get("temperature", 0.5)),
            tuple(dwa.get("prior", (0.45, 0.30, 0.25))),
        )

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Checks the context, then plans globally (ACO) and resets the DWA."""
        super().reset(context, seed=seed)
        self.nav.reset(context, seed=seed)

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Picks the DWA weights with the actor, then returns the DWA's (v, w) action."""
        if not isinstance(observation, Mapping):
            raise TypeError("PPODWAPolicy needs the dict observation (the DWA reads the lidar)")
        feats = self.nav.features(self._observation(observation), observation)
        logits = predict(self.model, feats, self.deterministic)
        return self.nav.act(observation, logits)

    def stats(self) -> dict[str, Any]:
        """The navigation policy's stats plus the mean learned weights."""
        return self.nav.stats()

    def overlay(self) -> dict[str, list[Any]]:
        """The navigation policy's overlay (path and chosen DWA arc)."""
        return self.nav.policy.overlay()


class ACOPPOPolicy(PPOPolicy):
    """PPO (v, ω) control along the robot's own ACO path (``aco_ppo``).

    The global layer is :class:`agents.path_following.PathFollower` with the planner settings
    stored in the checkpoint (``configs/planners/aco_dwa.yaml``'s ACO and replanning).

    Args:
        checkpoint: path of an ``aco_ppo`` zip written by ``agents.train``.
        n_waypoints: the K this caller expects; None takes the checkpoint's. A different K is
            a :class:`CheckpointError` (the network input has another size).
        planner_overrides: dotted overrides on top of the planner config stored in the
            checkpoint (e.g. ``{"global_planner.params.n_iterations": 400}``).
        cache: reuse plans per (start cell, goal cell) in this process (training-time
            evaluation); the evaluation plans every task afresh.
        deterministic: mean action (default) or sample.
        device: torch device.
        model: an in-memory model instead of a checkpoint.
        shield: planner config whose DWA tests (eq 15, dynamic TTC) filter the executed command
            (:class:`~baselines.local_controllers.shield.CommandShield`, ``docs/rl.md``); None:
            the actor's command is executed as it is.
        handover: seconds the robot may stand while the residual base would drive before the
            base drives alone for a second (:class:`~agents.residual.StallHandover`); None: off.
            Needs a residual checkpoint.

    Raises:
        CheckpointError: a checkpoint without path settings, or whose K or input size differs.
        ConfigError: a stored planner that no longer exists or has no global planner.
    """

    kind = "aco_ppo"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        *,
        n_waypoints: int | None = None,
        planner_overrides: Mapping[str, Any] | None = None,
        cache: bool = False,
        deterministic: bool = True,
        device: str = "cpu",
        model: Any = None,
        shield: str | None = None,
        handover: float | None = None,
    ) -> None:
        super().__init__(checkpoint, deterministic=deterministic, device=device, model=model)
        path = self.meta.get("path")
        if not isinstance(path, Mapping) or "n_waypoints" not in path:
            raise CheckpointError(
                f"checkpoint {self.source} has no path settings (metadata 'path': planner, "
                "n_waypoints, spacing); retrain it with agent: aco_ppo"
            )
        k = int(path["n_waypoints"])
        if n_waypoints is not None and int(n_waypoints) != k:
            raise CheckpointError(
                f"checkpoint {self.source} was trained with path.n_waypoints={k}, asked for "
                f"n_waypoints={n_waypoints}: pass n_waypoints={k} or retrain with K={n_waypoints}"
            )
        residual = bool(path.get("residual", False))
        expected = int(self.meta["n_rays"]) + 8 + n_features(k, residual)
        if int(self.meta["obs_dim"]) != expected:
            base = " + 2 base" if residual else ""
            raise CheckpointError(
                f"checkpoint {self.source}: obs_dim={self.meta['obs_dim']} does not match "
                f"lidar.n_rays={self.meta['n_rays']} + 8 + 2 x {k} waypoints + 1{base} = "
                f"{expected}; the zip is not an aco_ppo checkpoint of this code: retrain it"
            )
        over = dict(path.get("planner_overrides", {})) | dict(planner_overrides or {})
        self.follower = PathFollower(
            str(path.get("planner", "aco_dwa")),
            over,
            n_waypoints=k,
            spacing=float(path.get("spacing", 1.0)),
            cache=cache,
        )
        self.base = TrackerBase(str(path.get("base_planner", "aco"))) if residual else None
        self.shield = None if shield is None else make_shield(shield)
        if handover is not None and self.base is None:
            raise ConfigError(
                f"handover={handover} needs a residual aco_ppo checkpoint ({self.source} has "
                "path.residual false): drop handover or use a residual checkpoint"
            )
        self.handover = None if handover is None else StallHandover(float(handover))

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Checks the context, then plans the first path."""
        super().reset(context, seed=seed)
        self.follower.reset(context, seed=seed)
        if self.base is not None:
            self.base.reset(context)
        if self.shield is not None:
            self.shield.reset(context)
        if self.handover is not None:
            self.handover.reset(context.dt)
        self._context = context

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Replans if needed, then returns the actor's action on observation + path features."""
        if not isinstance(observation, Mapping):
            raise TypeError("ACOPPOPolicy needs the dict observation (it reads pose and goal)")
        self.follower.update(observation)
        extra = self.follower.features(np.asarray(observation["pose"], dtype=np.float64))
        if self.base is not None:
            extra = np.concatenate([extra, self.base.command(observation, self.follower)])
        obs = np.concatenate([self._observation(observation), extra]).astype(np.float32)
        action = np.asarray(predict(self.model, obs, self.deterministic))
        if self.base is not None:
            out = combine(self.base.last, action)
            if self.handover is not None:
                lim = self._context.robot.limits
                base_v = decode_action(self.base.last, lim)[0]
                measured = float(observation["velocity"][0])
                if self.handover.to_base(measured, base_v, decode_action(out, lim)[0]):
                    out = self.base.last.copy()
        else:
            out = np.clip(action, -1.0, 1.0).astype(np.float32)
        if self.shield is None:
            return out
        return self._shielded(observation, out)

    def _shielded(
        self, observation: Mapping[str, NDArray[np.float32]], action: NDArray[np.float32]
    ) -> NDArray[np.float32]:
        """The action after the command shield (``shield``)."""
        assert self.shield is not None
        lim = self._context.robot.limits
        pose = np.asarray(observation["pose"], dtype=np.float64)
        scan = self.base.scan if self.base is not None else None
        if scan is None:
            ctx = self._context
            scan = process_scan(
                observation["lidar"], ctx.ray_angles, pose, ctx.lidar.range, self.follower.field
            )
        v, w = decode_action(action, lim)
        v, w = self.shield.filter(pose.tolist(), v, w, scan)
        return encode_action(v, w, lim)

    def stats(self) -> dict[str, Any]:
        """The global layer's plan counts (and the shield's, when it is on)."""
        out = self.follower.stats()
        if self.shield is not None:
            st = self.shield.stats
            out |= {"shield_slowed": st.slowed, "shield_stopped": st.stopped}
        if self.handover is not None:
            out |= {"handovers": self.handover.count}
        return out

    def overlay(self) -> dict[str, list[Any]]:
        """The planned path."""
        path = self.follower.path
        return {"polylines": [] if path is None else [(path.copy(), (40, 110, 255))], "markers": []}
