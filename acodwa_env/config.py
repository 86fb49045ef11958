"""Typed, validated, frozen configuration of the warehouse environment.

Every field has a unit and a description; unknown keys are errors. Configs load from YAML files
in ``configs/env/`` and accept dotted overrides such as ``n_robots=8`` or ``robot.v_max=1.5``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import DriveLimits

_M = TypeVar("_M", bound=BaseModel)

MAX_SUBSTEP_RATIO = 0.25
"""Largest motion of a body in one physics substep, as a fraction of the thinnest half-size.

Measured with ``scripts/substep_limit.py`` (``docs/reliability.md``, "Settings near the
limits"): at 0.25 the deepest overlap stays under 0.45 of the thinnest half-size and nothing
tunnels; at 0.5 a head-on robot pair reaches 0.77, and from 2.0 bodies pass through each other.
"""


class FrozenConfig(BaseModel):
    """The base of every configuration model: unknown keys are errors, values are frozen.

    NaN and inf are never valid: a NaN reward weight would silently poison every reward.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        # pydantic's lax mode reads True as 1: n_robots=True would build one robot
        field = cls.model_fields.get(info.field_name or "")
        if isinstance(value, bool) and field is not None and field.annotation in (int, float):
            raise ValueError(f"a number is expected, not the boolean {value}")
        return value


class RobotConfig(FrozenConfig):
    """Geometry, mass and drive limits of a handling robot (the paper: 0.7 x 0.5 m, 2 m/s)."""

    length: float = Field(0.7, gt=0, le=5, description="footprint length along heading, m")
    width: float = Field(0.5, gt=0, le=5, description="footprint width, m")
    mass: float = Field(
        100.0,
        ge=1.0,
        le=10_000,
        description="mass of the loaded robot, kg (at least 1 kg: at 1e-300 kg the moment of "
        "inertia underflows and the robot never moves)",
    )
    v_min: float = Field(0.0, ge=-2.0, le=0.0, description="lowest linear velocity, m/s")
    v_max: float = Field(2.0, gt=0, le=10, description="highest linear velocity, m/s")
    w_max: float = Field(2.5, gt=0, le=10, description="highest angular speed, rad/s")
    a_lin: float = Field(1.0, gt=0, le=20, description="linear acceleration, m/s^2")
    a_brake: float = Field(1.0, gt=0, le=20, description="linear deceleration, m/s^2")
    alpha: float = Field(3.0, gt=0, le=50, description="angular acceleration, rad/s^2")
    max_force: float = Field(
        1500.0, gt=0, description="traction force bound of the drive joint, N (tank pattern)"
    )
    max_torque: float = Field(1500.0, gt=0, description="torque bound of the drive joint, N m")

    @property
    def limits(self) -> DriveLimits:
        """The drive limits shared with the planners."""
        return DriveLimits(self.v_min, self.v_max, self.w_max, self.a_lin, self.a_brake, self.alpha)

    @property
    def radius(self) -> float:
        """Half-diagonal of the footprint, m (circle that contains the robot)."""
        return 0.5 * math.hypot(self.length, self.width)


class LidarConfig(FrozenConfig):
    """Planar range sensor centred on the robot."""

    n_rays: int = Field(32, ge=1, le=1024, description="number of rays")
    fov: float = Field(
        2 * math.pi, gt=0, le=2 * math.pi, description="field of view, rad, centred on heading"
    )
    range: float = Field(5.0, gt=0, le=100, description="maximum range, m")
    noise_std: float = Field(0.0, ge=0, le=1, description="Gaussian range noise, m")


class PhysicsConfig(FrozenConfig):
    """Time stepping and contact settings of the pymunk world."""

    dt: float = Field(0.1, gt=0, le=1, description="control period, s")
    substeps: int = Field(8, ge=1, le=100, description="physics steps per control step")
    collision_slop: float = Field(0.01, ge=0, le=0.1, description="allowed overlap, m")
    debounce: float = Field(
        0.2, ge=0, le=10, description="separation needed before a pair counts again, s"
    )
    near_miss_distance: float = Field(
        0.1, ge=0, le=2, description="footprint clearance that counts as a near miss, m"
    )


class ObstacleConfig(FrozenConfig):
    """Moving obstacles that are not agents: workers (circles) and carts (boxes)."""

    n_workers: int = Field(0, ge=0, le=256, description="number of walking workers")
    worker_radius: float = Field(0.25, gt=0, le=2, description="worker radius, m")
    worker_speed: float = Field(1.0, ge=0, le=5, description="worker walking speed, m/s")
    n_carts: int = Field(0, ge=0, le=256, description="number of pushed carts")
    cart_length: float = Field(1.0, gt=0, le=5, description="cart length, m")
    cart_width: float = Field(0.6, gt=0, le=5, description="cart width, m")
    cart_speed: float = Field(0.6, ge=0, le=5, description="cart speed, m/s")
    route: Literal["random_waypoints", "patrol"] = Field(
        "random_waypoints",
        description="random_waypoints: walk A* routes to random free cells; patrol: back and "
        "forth between two random free cells",
    )
    patience: float | None = Field(
        5.0,
        gt=0,
        le=3600,
        description="seconds a worker or cart waits for a robot standing in its way before it "
        "takes another route (one whose first leg no robot blocks); null: it waits as long as "
        "the robot stands there",
    )


class TaskConfig(FrozenConfig):
    """How robots get starts and goals."""

    mode: Literal["single", "handling"] = Field(
        "single",
        description="single: one goal per robot, the episode ends at arrival; handling: a robot "
        "that arrives gets its next task (pick-up shelf face <-> drop-off station)",
    )
    starts: list[tuple[float, float, float]] | None = Field(
        None, description="explicit start poses (x m, y m, theta rad), one per robot"
    )
    goals: list[tuple[float, float]] | None = Field(
        None, description="explicit goals (x m, y m), one per robot"
    )
    scenario: str | None = Field(None, description="MovingAI .scen file for starts and goals")
    scenario_offset: int = Field(0, ge=0, description="first scenario row used")
    min_distance: float = Field(
        5.0, ge=0, description="minimum start-goal straight distance for random tasks, m"
    )
    goal_tolerance: float = Field(0.3, gt=0, le=5, description="arrival radius, m")


class RewardConfig(FrozenConfig):
    """Weights of the named reward terms (see WarehouseEnv's docstring)."""

    progress: float = Field(1.0, description="per metre of shortest-path distance gained")
    goal: float = Field(10.0, description="on reaching a goal")
    collision_robot: float = Field(-5.0, description="per new robot-robot collision event")
    collision_static: float = Field(-2.0, description="per new robot-shelf/wall event")
    collision_obstacle: float = Field(-5.0, description="per new robot-worker/cart event")
    time: float = Field(-0.01, description="per control step")


class PerceptionConfig(FrozenConfig):
    """Camera obstacle positioning (paper eqs 1-8) added to the observations."""

    enabled: bool = Field(False, description="add a 'detections' observation (needs OpenCV)")
    n_slots: int = Field(8, ge=1, le=64, description="detections kept, nearest first")
    every: int = Field(
        1, ge=1, le=100, description="camera frame every N control steps; held in between"
    )
    camera: dict[str, Any] = Field(
        default_factory=dict, description="acodwa_env.perception.CameraConfig fields"
    )
    pipeline: dict[str, Any] = Field(
        default_factory=dict, description="acodwa_env.perception.PipelineConfig fields"
    )
    lighting: dict[str, Any] = Field(
        default_factory=dict, description="acodwa_env.perception.LightingConfig fields"
    )
    noise: bool = Field(True, description="sensor noise from the episode's noise stream")


class EnvConfig(FrozenConfig):
    """Complete configuration of a :class:`acodwa_env.env.WarehouseEnv`."""

    layout: str = Field("paper_30x30", description="packaged layout name or map file path")
    cell_size: float = Field(1.0, ge=0.05, le=10, description="cell size of ASCII/MovingAI maps, m")
    n_robots: int = Field(4, ge=1, le=512, description="number of robots (agents)")
    max_cycles: int = Field(600, ge=1, le=1_000_000, description="control steps per episode")
    robot: RobotConfig = Field(default_factory=RobotConfig)
    lidar: LidarConfig = Field(default_factory=LidarConfig)
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)
    obstacles: ObstacleConfig = Field(default_factory=ObstacleConfig)
    tasks: TaskConfig = Field(default_factory=TaskConfig)
    rewards: RewardConfig = Field(default_factory=RewardConfig)
    perception: PerceptionConfig = Field(default_factory=PerceptionConfig)
    finished_robots: Literal["obstacle", "remove"] = Field(
        "obstacle", description="obstacle: robots that arrived stay parked; remove: they vanish"
    )
    terminate_on_collision: bool = Field(False, description="end a robot's episode on contact")
    fleet_channel: bool = Field(
        False,
        description="give policies an explicit channel to share their own data "
        "(EpisodeContext.fleet, acodwa_env.fleet); off: sensors only, as in the paper",
    )
    observation: Literal["dict", "flat"] = Field(
        "dict", description="dict observations, or one flat normalised Box for MLP learners"
    )
    infos: Literal["numeric", "full"] = Field(
        "numeric",
        description="numeric: flat infos with fixed keys (tensor-friendly); full: also the nested "
        "collisions/in_contact/reward_terms dicts and the reset context",
    )
    render_lidar: bool = Field(False, description="draw lidar rays in renders")
    render_size: int = Field(600, ge=64, le=4096, description="rendered frame edge, pixels")

    @model_validator(mode="after")
    def _check_tasks(self) -> EnvConfig:
        for key in ("starts", "goals"):
            val = getattr(self.tasks, key)
            if val is not None and len(val) != self.n_robots:
                raise ValueError(
                    f"tasks.{key} has {len(val)} entries but n_robots is {self.n_robots}; "
                    "give one per robot"
                )
        # a Nav2 map brings its own resolution: the env checks its shelves once it is loaded
        grid_map = not self.layout.lower().endswith((".yaml", ".yml"))
        statics = {"cell_size / 2": self.cell_size / 2} if grid_map else {}
        problem = substep_motion_problem(self, statics)
        if problem:
            raise ValueError(problem)
        return self


def substep_motion_problem(cfg: EnvConfig, statics: Mapping[str, float]) -> str | None:
    """Why a body could tunnel in one physics substep, or None when the motion is bounded.

    The fastest body (robots at ``robot.v_max`` or ``-robot.v_min``, workers and carts at their
    speed when there are any) moves ``speed * physics.dt / physics.substeps`` per substep. That
    must stay within :data:`MAX_SUBSTEP_RATIO` of the thinnest half-size among the robot, the
    workers, the carts and ``statics``.

    Args:
        cfg: the configuration.
        statics: half-sizes of static bodies (m), keyed by how the message names them.

    Returns:
        A message naming the values and the substeps needed, or None.
    """
    rob, ob, ph = cfg.robot, cfg.obstacles, cfg.physics
    speeds = {"robot.v_max": rob.v_max, "-robot.v_min": -rob.v_min}
    halves = {
        "robot.length / 2": rob.length / 2,
        "robot.width / 2": rob.width / 2,
        **statics,
    }
    if ob.n_workers:
        speeds["obstacles.worker_speed"] = ob.worker_speed
        halves["obstacles.worker_radius"] = ob.worker_radius
    if ob.n_carts:
        speeds["obstacles.cart_speed"] = ob.cart_speed
        halves["obstacles.cart_length / 2"] = ob.cart_length / 2
        halves["obstacles.cart_width / 2"] = ob.cart_width / 2
    fast = max(speeds, key=speeds.__getitem__)
    thin = min(halves, key=halves.__getitem__)
    step = speeds[fast] * ph.dt / ph.substeps
    allowed = MAX_SUBSTEP_RATIO * halves[thin]
    if step <= allowed:
        return None
    need = math.ceil(speeds[fast] * ph.dt / allowed)
    fix = (
        f"raise physics.substeps to >= {need}"
        if need <= PhysicsConfig.model_fields["substeps"].metadata[-1].le
        else f"lower physics.dt (at most {allowed * 100 / speeds[fast]:.4g} s at 100 substeps)"
    )
    return (
        f"bodies would tunnel: the fastest body moves {step:.4g} m per physics substep "
        f"({fast}={speeds[fast]:g} m/s x physics.dt={ph.dt:g} s / physics.substeps="
        f"{ph.substeps}), more than {MAX_SUBSTEP_RATIO:g} x the thinnest half-size "
        f"{thin} = {halves[thin]:.4g} m; {fix}, or lower {fast} or enlarge that body"
    )


def format_validation_error(
    exc: ValidationError, where: str = "", what: str = "configuration"
) -> str:
    """One line per offending key: its dotted path, what is wrong, and the value given.

    Args:
        exc: pydantic's error.
        where: where the data came from (`` in configs/env/x.yaml``), appended to the title.
        what: what was being validated ("configuration", "experiment", ...).

    Returns:
        The message of the ConfigError raised for it.
    """
    lines = [f"invalid {what}{where}:"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "<root>"
        if err["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; see the config class for allowed keys)"
        elif err["type"] == "missing":
            msg = "required key is missing"
        elif not err["loc"]:  # a whole-model check: its message names the values
            msg = str(err["ctx"]["error"]) if "error" in err.get("ctx", {}) else err["msg"]
        else:
            msg = f"{err['msg']}; got {err.get('input')!r}"
        lines.append(f"  {loc}: {msg}")
    return "\n".join(lines)


def parse_overrides(overrides: Iterable[str] | Mapping[str, Any]) -> dict[str, Any]:
    """Turns dotted overrides (``"robot.v_max=1.5"``) into a nested dict.

    Args:
        overrides: strings ``key.sub=value`` (values parsed as YAML) or a mapping of dotted keys.

    Returns:
        A nested dict ready to merge into a config dict.

    Raises:
        ConfigError: if a string has no ``=``.
    """
    items: list[tuple[str, Any]] = []
    if isinstance(overrides, Mapping):
        items = list(overrides.items())
    else:
        for item in overrides:
            if "=" not in item:
                raise ConfigError(f"override {item!r} must look like key=value (n_robots=8)")
            key, raw = item.split("=", 1)
            try:
                value = yaml.safe_load(raw)
            except yaml.YAMLError as exc:
                raise ConfigError(
                    f"override {key.strip()}: value {raw!r} is not valid YAML ({exc})"
                ) from None
            items.append((key.strip(), value))
    nested: dict[str, Any] = {}
    for key, value in items:
        parts = key.split(".")
        node = nested
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r} conflicts with another override")
        node[parts[-1]] = value
    return nested


def deep_merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively merges ``extra`` into a copy of ``base``."""
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def read_yaml_mapping(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """Reads a YAML file that must hold a mapping (an empty file is an empty mapping).

    Args:
        path: the file.
        what: how error messages name the file ("experiment file", ...).

    Returns:
        The mapping.

    Raises:
        ConfigError: if the file is missing, unreadable, not UTF-8, not YAML, or not a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path} does not exist")
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as exc:
        raise ConfigError(f"{what} {path} cannot be read as YAML: {exc}") from None
    if loaded is None:
        return {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{what} {path} must hold a mapping, got {type(loaded).__name__}")
    return loaded


SHIPPED_CONFIGS = "acodwa_configs"


def shipped_config(group: str, name: str) -> Path:
    """The path of a shipped config ``configs/<group>/<name>.yaml`` (package ``acodwa_configs``).

    Works from a source checkout, an editable install and a wheel alike.

    Args:
        group: ``"env"``, ``"planners"``, ``"train"`` or ``"experiments"``.
        name: the file stem, e.g. ``"paper_single"``.

    Raises:
        ConfigError: naming the shipped configs of ``group`` if there is no such file.
    """
    folder = resources.files(SHIPPED_CONFIGS).joinpath(group)
    path = folder.joinpath(f"{name}.yaml")
    if not path.is_file():
        names = sorted(shipped_config_names(group))
        raise ConfigError(f"no shipped {group} config {name!r}; shipped: {names}")
    return Path(str(path))


def shipped_config_names(group: str) -> list[str]:
    """The stems of the shipped configs of ``group`` (``configs/<group>/*.yaml``)."""
    folder = resources.files(SHIPPED_CONFIGS).joinpath(group)
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _config_file(source: str | Path) -> Path:
    """A YAML path, or the shipped env config of that name (``"paper_single"``)."""
    path = Path(source)
    if path.exists() or path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
        return path
    return shipped_config("env", str(source))


def load_config(
    source: str | Path | Mapping[str, Any] | EnvConfig | None = None,
    overrides: Iterable[str] | Mapping[str, Any] | None = None,
) -> EnvConfig:
    """Builds a validated :class:`EnvConfig`.

    Args:
        source: a YAML path, the name of a shipped env config (``"paper_single"``, see
            :func:`shipped_config_names`), a dict, an existing config, or None for the defaults.
        overrides: dotted overrides applied on top (``["n_robots=8"]`` or ``{"n_robots": 8}``).

    Returns:
        The frozen config.

    Raises:
        ConfigError: on a missing file, invalid YAML, an unknown key or an invalid value; the
            message names each offending key.
    """
    if isinstance(source, str | Path):
        source = _config_file(source)
    return load_model(EnvConfig, source, overrides, what="configuration", file="config file")


def load_model(
    model: type[_M],
    source: str | Path | Mapping[str, Any] | BaseModel | None,
    overrides: Iterable[str] | Mapping[str, Any] | None = None,
    *,
    what: str = "configuration",
    file: str = "config file",
) -> _M:
    """Validates a pydantic model from a YAML path, a mapping or a model, plus dotted overrides.

    Args:
        model: the model class (``EnvConfig``, the training config, ...).
        source: a YAML path, a dict, an existing model, or None for the defaults.
        overrides: dotted overrides applied on top.
        what: how the error title names the data ("training configuration").
        file: how a file error names the file ("training config").

    Returns:
        The validated (frozen) model.

    Raises:
        ConfigError: naming each offending key, or the unreadable file.
    """
    where = ""
    if source is None:
        data: dict[str, Any] = {}
    elif isinstance(source, BaseModel):
        data = source.model_dump()
    elif isinstance(source, Mapping):
        data = dict(source)
    elif isinstance(source, (str, Path)):
        path = Path(source)
        where = f" in {path}"
        data = read_yaml_mapping(path, file)
    else:
        raise ConfigError(
            f"{what}: expected a YAML path, a mapping, a config ({model.__name__}) or None, got "
            f"{type(source).__name__} {source!r} (keyword arguments such as n_robots=4 go by name)"
        )
    if overrides:
        data = deep_merge(data, parse_overrides(overrides))
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, where, what)) from None
