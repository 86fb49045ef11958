"""Policy factory: ``make_policy("aco_dwa")`` builds a policy from ``configs/planners/<name>.yaml``.

A planner YAML has four sections, each validated (unknown keys raise
:class:`acodwa_env.errors.ConfigError` naming the key)::

    global_planner: {name: aco, params: {n_ants: 50, n_iterations: 800}}   # or null
    local_controller: {name: dwa, params: {...}}                            # dwa | tracker
    weights: {name: aco_gap, params: {...}}                                 # or null
    navigation: {lookahead: 1.5, replan_block_time: 3.0}

``policy: random`` (no other section) gives :class:`acodwa_env.policy.RandomPolicy`. Overrides use
dotted keys: ``make_policy("aco_dwa", **{"local_controller.params.n_w": 15})`` or nested dicts.
``"module:attr"`` names are resolved by import (Gymnasium's ``entry_point``): a class or factory
called with the overrides.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError

from acodwa_env.config import (
    FrozenConfig,
    deep_merge,
    format_validation_error,
    parse_overrides,
    shipped_config,
    shipped_config_names,
)
from acodwa_env.errors import ConfigError
from acodwa_env.policy import Policy, RandomPolicy
from baselines.fleet.policy import FleetPolicy
from baselines.fleet.yielding import PriorityYield
from baselines.global_planners.base import make_global_planner
from baselines.local_controllers.aco_weights import GapPheromoneWeights
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.tracker import PurePursuitTracker
from baselines.navigation_policy import NavigationPolicy

LOCAL_CONTROLLERS = {"dwa": DynamicWindowController, "tracker": PurePursuitTracker}
WEIGHT_ADAPTERS = {"aco_gap": GapPheromoneWeights}


class ComponentSpec(FrozenConfig):
    """A registered component and its constructor parameters."""

    name: str = Field(description="registry key")
    params: dict[str, Any] = Field(default_factory=dict, description="constructor parameters")


class NavigationSpec(FrozenConfig):
    """Parameters of :class:`~baselines.navigation_policy.NavigationPolicy`."""

    lookahead: float = Field(1.5, gt=0, description="target distance along the path, m")
    replan_block_time: float = Field(3.0, gt=0, description="blocked time before replanning, s")
    goal_change_tolerance: float = Field(0.5, gt=0, description="goal move that replans, m")
    inflate: bool = Field(True, description="inflate the grid by half the robot width")
    inflation_margin: float = Field(
        0.05, ge=0, le=1, description="added to that inflation, m (no-op on 1 m cells)"
    )
    block_radius: float = Field(3.0, gt=0, description="dynamic points marked on replan, m")
    on_unreachable: Literal["raise", "straight"] = Field("raise", description="fallback")
    local_path_length: float = Field(8.0, gt=0, description="path handed to the critics, m")
    corner_speed: float = Field(0.8, gt=0, description="speed at a 90° path turn, m/s")
    corner_margin: float = Field(0.0, ge=0, description="corner speed this far before it, m")
    corner_span: float = Field(
        1.5, ge=0, description="a corner's turn sums the vertex turns this far along it, m"
    )
    obstacle_source: Literal["lidar", "camera", "fused"] = Field(
        "lidar", description="dynamic obstacles from the lidar, the camera detections, or both"
    )
    track_obstacles: bool = Field(True, description="estimate dynamic obstacle velocities")
    tracker: dict[str, float] | None = Field(None, description="ObstacleTracker parameters")
    traffic: dict[str, float] | None = Field(
        None, description="TrafficRules parameters (keep right, yield); None: off"
    )
    regulated: bool = Field(True, description="slow to v_max·cos α for an off-axis target")
    global_gap_heuristic: bool = Field(
        False, description="ACO heuristic × (1 − κ·ζ_static), docs/algorithms.md §3.2"
    )
    gap_kappa: float = Field(0.5, ge=0, le=1, description="κ of the global gap heuristic")
    gap_radius: float = Field(3.0, gt=0, description="sensing radius of ζ_static, m")
    prune_margin: float | None = Field(
        None, gt=0, description="follow the line-of-sight-pruned path (clearance, m); None: off"
    )
    replan_iterations: int | None = Field(
        None, ge=1, description="iterations of every global plan after the first; None: full"
    )
    adjust_threshold: float | None = Field(
        None, gt=0, description="eq (10): shift path nodes less clear than this from shelves, m"
    )


class CheckpointSpec(FrozenConfig):
    """A learned policy: a checkpoint scheme of :data:`CHECKPOINT_SCHEMES` and its file."""

    scheme: str = Field(description="checkpoint scheme, e.g. 'aco_ppo'")
    path: str = Field(description="checkpoint file, relative to the working folder or the repo")
    params: dict[str, Any] = Field(default_factory=dict, description="constructor parameters")


class PlannerConfig(FrozenConfig):
    """A complete scripted policy (or, with ``policy: checkpoint``, a learned one)."""

    policy: Literal["navigation", "random", "fleet", "checkpoint"] = Field(
        "navigation", description="policy kind"
    )
    checkpoint: CheckpointSpec | None = Field(
        None, description="the learned policy (policy: checkpoint)"
    )
    description: str = Field("", description="what the policy is")
    global_planner: ComponentSpec | None = Field(None, description="None: plain DWA")
    local_controller: ComponentSpec | None = Field(None, description="dwa or tracker")
    weights: ComponentSpec | None = Field(None, description="DWA weight adapter (ACO-DWA)")
    navigation: NavigationSpec = Field(default_factory=NavigationSpec)
    fleet: dict[str, Any] = Field(
        default_factory=dict, description="FleetPolicy parameters (policy: fleet)"
    )


def available_policies() -> list[str]:
    """Names of the planner configs shipped in ``configs/planners``."""
    return shipped_config_names("planners")


def load_planner_config(name: str, overrides: dict[str, Any] | None = None) -> PlannerConfig:
    """Loads and validates ``configs/planners/<name>.yaml`` (or a YAML path).

    Raises:
        ConfigError: for a missing file, invalid YAML, or an invalid/unknown key.
    """
    if name.endswith((".yaml", ".yml")):
        path = Path(name)
    elif name in available_policies():
        path = shipped_config("planners", name)
    else:
        path = Path("configs", "planners", f"{name}.yaml")
    if not path.exists():
        raise ConfigError(
            f"unknown policy {name!r}: no {path}; choose one of {available_policies()} "
            "or a 'module:attr' entry point"
        )
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}") from exc
    if overrides:
        data = deep_merge(data, parse_overrides(overrides))
    try:
        return PlannerConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, f" {path}", "planner config")) from None


def _construct(kind: str, registry: dict[str, Any], spec: ComponentSpec, **extra: Any) -> Any:
    if spec.name not in registry:
        raise ConfigError(f"unknown {kind} {spec.name!r}; choose one of {sorted(registry)}")
    cls = registry[spec.name]
    allowed = set(inspect.signature(cls).parameters)
    for key in spec.params:
        if key not in allowed:
            raise ConfigError(
                f"{kind} {spec.name!r}: unknown parameter {key!r}; allowed: {sorted(allowed)}"
            )
    return cls(**spec.params, **extra)


def build_global_planner(spec: ComponentSpec) -> Any:
    """The global planner a planner config names (``astar``, ``aco``, ``ga``), with its params."""
    # importing the modules registers "astar", "aco" and "ga"
    for mod in ("astar", "aco", "ga"):
        importlib.import_module(f"baselines.global_planners.{mod}")
    from baselines.global_planners.base import GLOBAL_PLANNERS

    if spec.name in GLOBAL_PLANNERS:
        allowed = set(inspect.signature(GLOBAL_PLANNERS[spec.name]).parameters)
        for key in spec.params:
            if key not in allowed:
                raise ConfigError(
                    f"global planner {spec.name!r}: unknown parameter {key!r}; "
                    f"allowed: {sorted(allowed)}"
                )
    return make_global_planner(spec.name, **spec.params)


def resolve(entry_point: str) -> Any:
    """Imports ``"module:attr"`` (``attr`` may be dotted) and returns the attribute.

    Raises:
        ConfigError: if the string is malformed, the module is missing or has no such attribute.
    """
    if entry_point.count(":") != 1:
        raise ConfigError(f"entry point {entry_point!r} must look like 'package.module:attr'")
    mod_name, attr = entry_point.split(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(
            f"cannot import {mod_name!r} for entry point {entry_point!r}: {exc}"
        ) from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


#: Checkpoint schemes of policy specs: ``"<scheme>:<path>"`` loads ``path`` with the class named
#: here. They are entry points (data), so the registry never imports the learners' packages
#: statically: ``agents`` sits above ``baselines`` (docs/architecture.md).
CHECKPOINT_SCHEMES: dict[str, str] = {
    "ppo": "agents.ppo:PPOPolicy",
    "aco_ppo": "agents.ppo:ACOPPOPolicy",
}


def register_checkpoint_scheme(scheme: str, entry_point: str) -> None:
    """Adds a ``"<scheme>:<checkpoint path>"`` policy spec (the class must have ``load(path)``)."""
    if not scheme.isidentifier():
        raise ConfigError(f"checkpoint scheme {scheme!r} must be an identifier, e.g. 'ppo'")
    CHECKPOINT_SCHEMES[scheme] = entry_point


def _checkpoint_policy(name: str, spec: CheckpointSpec | None) -> Policy:
    """The learned policy of a ``policy: checkpoint`` config (path: as given, else the repo's)."""
    if spec is None:
        raise ConfigError(
            f"policy {name!r}: policy 'checkpoint' needs checkpoint: {{scheme: ..., path: ...}}"
        )
    if spec.scheme not in CHECKPOINT_SCHEMES:
        raise ConfigError(
            f"policy {name!r}: unknown checkpoint scheme {spec.scheme!r}; "
            f"choose one of {sorted(CHECKPOINT_SCHEMES)}"
        )
    path = Path(spec.path)
    if not path.is_absolute() and not path.exists():
        path = Path(__file__).resolve().parent.parent / path
    return resolve(CHECKPOINT_SCHEMES[spec.scheme])(str(path), **spec.params)


#: ``"<stack>+priority"`` wraps the stack with priority yielding over the fleet channel.
PRIORITY_SUFFIX = "+priority"


def make_policy(name: str, **overrides: Any) -> Policy:
    """Builds a policy by config name (``"aco_dwa"``), YAML path, or ``"module:attr"``.

    Args:
        name: ``aco_dwa``, ``aco_dwa_fixed``, ``aco``, ``ga``, ``dwa``, ``astar_dwa``, ``random``,
            ``fleet_prioritized``, any of these with ``+priority`` (priority yielding), a YAML
            path, or an entry point ``"pkg.module:attr"`` (called with ``**overrides``).
        **overrides: dotted config overrides (``**{"weights.params.k_th": 4}``) or nested dicts.

    Returns:
        A policy implementing :class:`acodwa_env.policy.Policy`.

    Raises:
        ConfigError: for an unknown name, key or parameter.
    """
    if ":" in name and not name.endswith((".yaml", ".yml")):
        return resolve(name)(**overrides)
    if name.endswith(PRIORITY_SUFFIX):  # docs/planners.md, "Fleet coordination"
        return PriorityYield(make_policy(name[: -len(PRIORITY_SUFFIX)], **overrides), name=name)
    cfg = load_planner_config(name, overrides)
    if cfg.policy == "random":
        return RandomPolicy()
    if cfg.policy == "checkpoint":
        return _checkpoint_policy(name, cfg.checkpoint)
    if cfg.policy == "fleet":
        return _construct(
            "fleet policy", {"fleet": FleetPolicy}, ComponentSpec(name="fleet", params=cfg.fleet)
        )
    if cfg.local_controller is None:
        raise ConfigError(f"policy {name!r}: local_controller is required (dwa or tracker)")
    extra: dict[str, Any] = {}
    if cfg.weights is not None:
        if cfg.local_controller.name != "dwa":
            raise ConfigError(f"policy {name!r}: weights adapters need local_controller 'dwa'")
        extra["weight_adapter"] = _construct("weight adapter", WEIGHT_ADAPTERS, cfg.weights)
    local = _construct("local controller", LOCAL_CONTROLLERS, cfg.local_controller, **extra)
    planner = None if cfg.global_planner is None else build_global_planner(cfg.global_planner)
    policy_name = Path(name).stem if name.endswith((".yaml", ".yml")) else name
    return NavigationPolicy(planner, local, name=policy_name, **cfg.navigation.model_dump())
