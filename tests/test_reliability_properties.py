"""Property-based robustness tests: bad actions, configs and layouts fail cleanly.

Each property feeds hypothesis-generated input to a public entry point and accepts exactly two
outcomes: a valid result, or the package's own error (``ActionError``, ``ConfigError``,
``LayoutError``, ``TaskError``). Any other exception, a crash inside pymunk, a NaN in the output
or a state change after a refused action fails the test. Regression tests for bugs found here
are at the end of the file, skipped until the owner fixes them (see docs/reliability.md).
Each property runs 60 examples (about 10 s for the file); ``RELIABILITY_EXAMPLES=1000`` runs
the long version.
"""

from __future__ import annotations

import math
import os
import pickle
import re
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from annotated_types import Ge, Gt, Le, Lt
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pydantic import BaseModel

import acodwa_env
from acodwa_env.config import MAX_SUBSTEP_RATIO, EnvConfig, load_config
from acodwa_env.errors import ActionError, ConfigError, LayoutError, TaskError
from acodwa_env.layouts import load_layout
from acodwa_env.layouts.loaders import parse_ascii

SMALL = "small_warehouse_12x12"
# RELIABILITY_EXAMPLES=1000 runs the long version recorded in docs/reliability.md
FAST = settings(
    max_examples=int(os.environ.get("RELIABILITY_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


# ----------------------------------------------------------------------------- helpers
@cache
def _base_env() -> Any:
    """A small env that never ends (handling mode, huge max_cycles), reset once."""
    env = acodwa_env.parallel_env(
        layout=SMALL, n_robots=2, max_cycles=1_000_000, tasks={"mode": "handling"},
        obstacles={"n_workers": 1},
    )  # fmt: skip
    env.reset(seed=0)
    return env


def _fresh_env() -> Any:
    """An independent copy of the base env (pickle round trip: same state, own pymunk space)."""
    return pickle.loads(pickle.dumps(_base_env()))


def _snapshot(env: Any) -> tuple:
    world = env.unwrapped.world
    bodies = [(tuple(r.body.position), r.body.angle, tuple(r.body.velocity)) for r in world.robots]
    obst = [tuple(o.body.position) for o in world.obstacles]
    return (env.unwrapped.num_cycles, world.time, list(env.agents), bodies, obst)


def _all_finite(value: Any) -> bool:
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    if isinstance(value, (bool, np.bool_, str)) or value is None:
        return True
    if isinstance(value, (int, float, np.number, np.ndarray, list, tuple)):
        arr = np.asarray(value)
        return arr.dtype.kind not in "fc" or bool(np.isfinite(arr).all())
    return True


# ----------------------------------------------------------------------------- actions
_FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
_SHAPES = st.sampled_from([(), (0,), (1,), (2,), (3,), (2, 1), (1, 2), (2, 2)])
_NUMERIC_DTYPES = st.sampled_from(
    [np.float16, np.float32, np.float64, np.int8, np.int32, np.int64, np.uint8, np.bool_]
)
_NUMERIC_ARRAYS = _NUMERIC_DTYPES.flatmap(
    lambda dt: hnp.arrays(dt, _SHAPES, elements=hnp.from_dtype(np.dtype(dt)))
)
_SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0])
_PLAIN = st.one_of(
    st.lists(st.one_of(_FLOATS, _SPECIAL, st.integers(-(10**300), 10**300)), max_size=3),
    st.tuples(_SPECIAL, _SPECIAL),
    st.none(),
    st.text(max_size=5),
    st.binary(max_size=4),
    st.dictionaries(st.text(max_size=2), _FLOATS, max_size=2),
    st.lists(st.lists(_FLOATS, max_size=2), max_size=2),
    st.builds(object),
)
_WELL_SHAPED = st.one_of(
    hnp.arrays(np.float32, (2,), elements=st.floats(-1e6, 1e6, width=32)),
    hnp.arrays(np.float64, (2,), elements=st.floats(-1e6, 1e6)),
    hnp.arrays(np.int64, (2,), elements=st.integers(-100, 100)),
    st.tuples(st.floats(-5, 5), st.floats(-5, 5)).map(list),
)
ACTION_VALUES = st.one_of(_WELL_SHAPED, _NUMERIC_ARRAYS, _PLAIN)


def _expected_ok(value: Any) -> bool:
    """Whether the contract says ``value`` is a valid action (numeric, shape (2,), finite)."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        return False
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "biufO":
            return False
        if arr.dtype.kind == "O" and not all(
            isinstance(v, (bool, int, float, np.number)) and not isinstance(v, complex)
            for v in arr.ravel()
        ):
            return False  # strings, bytes, None inside an object array
        arr = arr.astype(np.float64)
    except (TypeError, ValueError):
        return False
    return arr.shape == (2,) and bool(np.isfinite(arr).all())


@FAST
@given(value=ACTION_VALUES, who=st.sampled_from(["robot_0", "robot_1"]))
def test_any_action_value_steps_or_raises_action_error(value: Any, who: str) -> None:
    """Every action value gives a valid step or ActionError, and an error changes nothing."""
    env = _fresh_env()
    before = _snapshot(env)
    acts: dict[str, Any] = {a: np.zeros(2, np.float32) for a in env.agents}
    acts[who] = value
    try:
        obs, rew, _, _, infos = env.step(acts)
    except ActionError as exc:
        event("ActionError")
        assert who in str(exc) or "actions" in str(exc)
        assert not _expected_ok(value), f"a valid action {value!r} was refused: {exc}"
        assert _snapshot(env) == before, "a refused action changed the env state"
        return
    event("valid step")
    assert _expected_ok(value), f"{value!r} should have raised ActionError"
    assert env.unwrapped.num_cycles == before[0] + 1
    assert _all_finite(obs) and _all_finite(rew) and _all_finite(infos)
    assert _all_finite(env.state())
    for a, o in obs.items():
        assert env.observation_space(a).contains(o)


@FAST
@given(
    a=st.tuples(
        st.floats(-1e300, 1e300, allow_nan=False), st.floats(-1e300, 1e300, allow_nan=False)
    )
)
def test_finite_actions_are_clipped_to_the_box(a: tuple[float, float]) -> None:
    """A finite action outside [-1, 1] moves the robot exactly as its clipped value does."""
    raw = np.array(a, dtype=np.float64)
    env_raw, env_clip = _fresh_env(), _fresh_env()
    zero = np.zeros(2, np.float32)
    for _ in range(3):
        out_raw = env_raw.step({"robot_0": raw, "robot_1": zero})
        out_clip = env_clip.step({"robot_0": np.clip(raw, -1, 1), "robot_1": zero})
    assert _snapshot(env_raw) == _snapshot(env_clip)
    np.testing.assert_array_equal(out_raw[4]["robot_0"]["pose"], out_clip[4]["robot_0"]["pose"])


_Z = np.zeros(2, np.float32)
_MAPPINGS = st.one_of(
    st.just({"robot_0": _Z, "robot_1": _Z}),
    st.just({"robot_1": _Z, "robot_0": [0.5, -0.5]}),
    st.dictionaries(st.sampled_from(["robot_2", "robot_9", "x"]), st.just(_Z), max_size=2).map(
        lambda extra: {"robot_0": _Z, "robot_1": _Z} | extra
    ),
    st.dictionaries(
        st.one_of(st.sampled_from(["robot_0", "robot_1", "robot_2", "", "ROBOT_0"]), st.text()),
        st.just(np.zeros(2, np.float32)),
        max_size=4,
    ),
    st.lists(st.just(np.zeros(2)), max_size=2),
    st.none(),
    st.text(max_size=4),
    st.just(np.zeros((2, 2))),
)


@FAST
@given(actions=_MAPPINGS)
def test_missing_and_unknown_agents_raise_action_error(actions: Any) -> None:
    """Anything but one action per live agent (and none for unknown agents) is ActionError."""
    env = _fresh_env()
    before = _snapshot(env)
    valid = isinstance(actions, dict) and set(actions) == {"robot_0", "robot_1"}
    event("valid" if valid else "ActionError")
    if valid:
        env.step(actions)
        assert env.unwrapped.num_cycles == before[0] + 1
        return
    with pytest.raises(ActionError):
        env.step(actions)
    assert _snapshot(env) == before


def test_actions_for_finished_agents_are_ignored() -> None:
    """After a robot has finished, an action for it (even NaN) is ignored, as documented."""
    grid = load_layout(SMALL).grid
    free = np.argwhere(~grid.occupied)  # (iy, ix) rows
    (y0, x0), (y1, x1) = free[0], free[-1]
    c0, c1 = grid.cell_to_world((int(x0), int(y0))), grid.cell_to_world((int(x1), int(y1)))
    env = acodwa_env.parallel_env(
        layout=SMALL, n_robots=2, max_cycles=50,
        tasks={"starts": [(*c0, 0.0), (*c1, 0.0)], "goals": [tuple(c0), tuple(c0)]},
    )  # fmt: skip
    env.reset(seed=0)
    _, _, term, _, _ = env.step({"robot_0": np.zeros(2), "robot_1": np.zeros(2)})
    assert term["robot_0"] and env.agents == ["robot_1"]
    env.step({"robot_0": np.array([np.nan, "x"], dtype=object), "robot_1": np.zeros(2)})
    assert env.unwrapped.num_cycles == 2
    with pytest.raises(ActionError, match="robot_1"):
        env.step({"robot_0": np.zeros(2)})


# ----------------------------------------------------------------------------- configs
def _numeric_fields() -> list[tuple[str, type, list[Any]]]:
    """(dotted key, int or float, bound metadata) of every numeric config field."""
    out: list[tuple[str, type, list[Any]]] = []

    def walk(model: type[BaseModel], prefix: str) -> None:
        for name, f in model.model_fields.items():
            ann = f.annotation
            if isinstance(ann, type) and issubclass(ann, BaseModel):
                walk(ann, f"{prefix}{name}.")
            elif ann in (int, float):
                out.append((f"{prefix}{name}", ann, list(f.metadata)))

    walk(EnvConfig, "")
    return out


NUMERIC = _numeric_fields()


def _in_bounds(value: float, meta: list[Any]) -> bool:
    for m in meta:
        if (
            (isinstance(m, Gt) and not value > m.gt)
            or (isinstance(m, Ge) and not value >= m.ge)
            or (isinstance(m, Lt) and not value < m.lt)
            or (isinstance(m, Le) and not value <= m.le)
        ):
            return False
    return True


def _bound_values(kind: type, meta: list[Any]) -> list[float]:
    """Each bound, just inside and just outside it, plus the non-finite values."""
    vals: list[float] = [math.nan, math.inf, -math.inf, -1e300, 1e300, 0, -1]
    for m in meta:
        b = next(getattr(m, k) for k in ("gt", "ge", "lt", "le") if hasattr(m, k))
        step = 1 if kind is int else max(abs(b), 1.0) * 1e-9
        vals += [b, b - step, b + step]
    return vals


def _expect_valid(value: Any, kind: type, meta: list[Any], key: str) -> bool | None:
    """Whether the bounds accept ``value``; None where either outcome is fine.

    NaN and inf are never valid config values (a NaN reward weight poisons every reward; an
    infinite force or speed is no robot), whatever the bounds.
    """
    if isinstance(value, float) and not math.isfinite(value):
        return False
    if kind is int and (not math.isfinite(value) or value != int(value)):
        return False
    if kind is int and isinstance(value, float) and abs(value) >= 2**53 and _in_bounds(value, meta):
        return None  # pydantic refuses floats too large for its integer parser (1e300)
    return _in_bounds(value, meta)


def _tunnels(key: str, value: Any) -> bool:
    """Whether the defaults with ``key=value`` move a body too far in one physics substep.

    The default config has no workers or carts: the fastest body is a robot, the thinnest a
    robot side or a one-cell shelf (docs/reliability.md, "Settings near the limits").
    """
    data = EnvConfig().model_dump()
    node = data
    parts = key.split(".")
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value
    rob, ph = data["robot"], data["physics"]
    step = max(rob["v_max"], -rob["v_min"]) * ph["dt"] / ph["substeps"]
    return step > MAX_SUBSTEP_RATIO * min(rob["length"], rob["width"], data["cell_size"]) / 2


def _dotted(key: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


@st.composite
def _field_and_value(draw: st.DrawFn) -> tuple[str, type, list[Any], Any]:
    key, kind, meta = draw(st.sampled_from(NUMERIC))
    value = draw(
        st.one_of(
            st.sampled_from(_bound_values(kind, meta)),
            st.floats(allow_nan=False),
            st.integers(-(10**7), 10**7),
        )
    )
    return key, kind, meta, value


@FAST
@given(fv=_field_and_value())
def test_numeric_fields_at_and_beyond_bounds(fv: tuple[str, type, list[Any], Any]) -> None:
    """Inside its bounds a field is accepted as given; outside, ConfigError names the key."""
    key, kind, meta, value = fv
    try:
        cfg = load_config(_dotted(key, value))
    except ConfigError as exc:
        event("ConfigError")
        assert key in str(exc), f"ConfigError for {key}={value!r} does not name the key: {exc}"
        expected = _expect_valid(value, kind, meta, key)
        if expected and _tunnels(key, value):
            assert "raise physics.substeps" in str(exc) or "lower physics.dt" in str(exc)
            return
        assert expected is not True, f"valid {key}={value!r} refused: {exc}"
        return
    event("valid config")
    assert _expect_valid(value, kind, meta, key) is not False, f"{key}={value!r} should fail"
    assert not _tunnels(key, value), f"{key}={value!r} moves a body too far per substep"
    got = cfg
    for p in key.split("."):
        got = getattr(got, p)
    assert got == value and type(got) is kind


_JUNK = st.one_of(
    st.text(alphabet="abcxyz-_ ", min_size=1, max_size=6),
    st.none(),
    st.lists(st.integers(), min_size=0, max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@FAST
@given(key=st.sampled_from([k for k, _, _ in NUMERIC]), value=_JUNK)
def test_wrong_types_name_the_key(key: str, value: Any) -> None:
    """A non-numeric value for a numeric field is a ConfigError naming that field."""
    with pytest.raises(ConfigError) as info:
        load_config(_dotted(key, value))
    assert key in str(info.value)


_SECTIONS = ["", "robot.", "lidar.", "physics.", "obstacles.", "tasks.", "rewards."]


@FAST
@given(
    section=st.sampled_from(_SECTIONS),
    name=st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12),
    as_override=st.booleans(),
)
def test_unknown_keys_are_named(section: str, name: str, as_override: bool) -> None:
    """Unknown keys, at the top level or in a section, dict or dotted override: ConfigError."""
    model: Any = EnvConfig
    if section:
        model = EnvConfig.model_fields[section[:-1]].annotation
    assume(name not in model.model_fields)
    key = section + name
    with pytest.raises(ConfigError) as info:
        if as_override:
            load_config(None, [f"{key}=1"])
        else:
            load_config(_dotted(key, 1))
    assert key in str(info.value)


@pytest.mark.parametrize(("key", "kind", "meta"), NUMERIC, ids=[k for k, _, _ in NUMERIC])
def test_every_bound_builds_a_working_env(key: str, kind: type, meta: list[Any]) -> None:
    """Each numeric field at (or just inside) each bound gives a working env or a clean error.

    2 robots, 1 worker and 1 cart on the small layout, reset and 5 steps at full speed; every
    output must be finite. TaskError/LayoutError are allowed (a valid config can still not fit
    the layout, e.g. 512 robots on 120 free cells).
    """
    values = []
    for m in meta:
        b = next(getattr(m, k) for k in ("gt", "ge", "lt", "le") if hasattr(m, k))
        inside = {Gt: 1, Ge: 0, Lt: -1, Le: 0}[type(m)]
        step = 1 if kind is int else max(abs(b), 1.0) * 1e-6
        values.append(kind(b + inside * step))
    if not meta:
        values = [kind(-1e6), kind(1e6)]
    for value in values:
        over = _dotted(key, value)
        base = {"layout": SMALL, "n_robots": 2, "obstacles": {"n_workers": 1, "n_carts": 1}}
        try:
            merged = load_config(base, {key: value}) if "." in key else load_config(base | over)
        except ConfigError as exc:  # too fast or too thin for 8 substeps: take the named fix
            need = re.search(r"raise physics\.substeps to >= (\d+)", str(exc))
            if need is None or key == "physics.substeps":
                assert "lower physics.dt" in str(exc) or key == "physics.substeps", str(exc)
                continue
            base["physics"] = {"substeps": int(need.group(1))}
            merged = load_config(base, {key: value}) if "." in key else load_config(base | over)
        try:
            env = acodwa_env.parallel_env(merged)
            obs, _ = env.reset(seed=0)
            assert _all_finite(obs)
            for _ in range(5):
                if not env.agents:
                    break
                out = env.step({a: np.array([1.0, 0.3]) for a in env.agents})
                assert all(_all_finite(x) for x in out), f"non-finite output with {key}={value}"
            assert _all_finite(env.state())
        except (TaskError, LayoutError):
            pass


def test_damaged_config_files(tmp_path: Path) -> None:
    """Missing files, bad YAML and non-mapping YAML are ConfigError naming the file."""
    cases = {"bad.yaml": "n_robots: [1,\n", "list.yaml": "- 1\n- 2\n", "scalar.yaml": "3\n"}
    for name, text in cases.items():
        p = tmp_path / name
        p.write_text(text)
        with pytest.raises(ConfigError, match=name):
            load_config(p)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")
    assert load_config(_write(tmp_path / "empty.yaml", "")) == EnvConfig()


def _write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


# ----------------------------------------------------------------------------- layouts
_CELLS = ".#@TOGPS"


def _try_env(spec: str) -> None:
    """Builds and resets a 1-robot env on a loaded layout: ok, TaskError/LayoutError, or the
    ConfigError asking for more substeps."""
    try:
        env = acodwa_env.parallel_env(layout=spec, n_robots=1, tasks={"min_distance": 0.0})
        obs, _ = env.reset(seed=0)
        out = env.step({a: np.array([1.0, 0.0]) for a in env.agents})
        assert _all_finite(obs) and all(_all_finite(x) for x in out)
        event("env stepped")
    except (TaskError, LayoutError) as exc:
        event(f"env {type(exc).__name__}")
    except ConfigError as exc:  # shelves too thin for the default substeps (a fine Nav2 map)
        assert "raise physics.substeps" in str(exc) or "lower physics.dt" in str(exc), str(exc)
        event("env ConfigError (substeps)")


_RECT_ROWS = st.tuples(st.integers(1, 9), st.integers(1, 7)).flatmap(
    lambda wh: st.lists(
        st.text(alphabet=_CELLS, min_size=wh[0], max_size=wh[0]), min_size=wh[1], max_size=wh[1]
    )
)


@FAST
@given(
    rows=st.one_of(
        _RECT_ROWS,
        st.lists(st.text(alphabet=_CELLS, min_size=1, max_size=9), min_size=1, max_size=7),
    ),
    junk=st.sampled_from(["", "", "", "", "x", "\t", " ", "1", "é", "\r"]),
    at=st.integers(0, 60),
)
def test_random_ascii_grids(rows: list[str], junk: str, at: int, tmp_path_factory: Any) -> None:
    """A random ASCII grid loads exactly (flipped occupancy) or is a LayoutError."""
    text = "\n".join(rows)
    if junk:
        text = text[:at] + junk + text[at:]
    lines = [ln.rstrip("\r") for ln in text.strip("\n").split("\n") if ln.strip() != ""]
    rect = bool(lines) and len({len(r) for r in lines}) == 1
    clean = all(c in _CELLS for r in lines for c in r)
    has_free = any(c not in "#@TO" for r in lines for c in r)
    try:
        layout = parse_ascii(text, name="h")
    except LayoutError:
        event("LayoutError")
        assert not (rect and clean and has_free), f"valid grid refused: {text!r}"
        return
    event("layout")
    assert rect and clean and has_free
    want = np.array([[c in "#@TO" for c in r] for r in lines])[::-1]
    np.testing.assert_array_equal(layout.grid.occupied, want)
    n_s = sum(r.count("S") for r in lines)
    assert layout.stations.shape == (n_s, 2)
    path = tmp_path_factory.mktemp("ascii") / "grid.txt"
    path.write_text(text)
    _try_env(str(path))


MAP = "type octile\nheight 4\nwidth 5\nmap\n.....\n.@@..\n..T..\n.....\n"


@st.composite
def _damaged_map(draw: st.DrawFn) -> str:
    lines = MAP.split("\n")
    op = draw(st.sampled_from(["header", "drop", "dup", "cut", "char", "swap"]))
    if op == "header":
        i = draw(st.integers(0, 3))
        word = draw(
            st.one_of(
                st.integers(-3, 9).map(str),
                st.sampled_from(["octile", "map", "", "4.0", "0x4", "height", "type octile"]),
                st.text(alphabet="abc 12", max_size=6),
            )
        )
        key = lines[i].split(" ")[0] if i < 3 else ""
        lines[i] = f"{key} {word}".strip() if draw(st.booleans()) and key else word
    elif op == "drop":
        del lines[draw(st.integers(0, len(lines) - 1))]
    elif op == "dup":
        i = draw(st.integers(0, len(lines) - 1))
        lines.insert(i, lines[i])
    elif op == "swap":
        i, j = draw(st.integers(0, 7)), draw(st.integers(0, 7))
        lines[i], lines[j] = lines[j], lines[i]
    text = "\n".join(lines)
    if op == "cut":
        text = text[: draw(st.integers(0, len(text)))]
    elif op == "char":
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.sampled_from(list("#.@x \t\nWS"))) + text[i + 1 :]
    return text


@FAST
@given(text=_damaged_map())
def test_damaged_movingai_maps(text: str, tmp_path_factory: Any) -> None:
    """A damaged MovingAI map is a LayoutError, or a layout of exactly the header's size."""
    path = tmp_path_factory.mktemp("movingai") / "m.map"
    path.write_text(text)
    try:
        layout = load_layout(str(path))
    except LayoutError:
        event("LayoutError")
        return
    event("layout")
    header = dict(ln.split() for ln in text.split("\n")[:3] if len(ln.split()) == 2)
    h, w = int(header["height"]), int(header["width"])
    assume(h >= 0)  # negative heights: test_regression_negative_movingai_height
    assert layout.grid.occupied.shape == (h, w)
    _try_env(str(path))


def _pgm(w: int, h: int, maxval: int, body: bytes, magic: bytes = b"P5") -> bytes:
    return magic + f"\n# comment\n{w} {h}\n{maxval}\n".encode() + body


_NAV2_DAMAGE = {
    "magic": ["P6", "P1", "XX", "p5"],
    "maxval": ["0", "1", "100", "65535"],
    "pixels": ["missing", "extra"],
    "truncate": ["header", "body"],
    "resolution": ["0", "-1", ".nan", ".inf", "1e-300", "0.05"],
    "origin": ["[0, 0]", "[0, 0, 0.5]", "0", "[1.5, -2, 0]"],
    "thresholds": ["occupied_thresh: 0.2\nfree_thresh: 0.5", "free_thresh: 0", "negate: 1"],
    "drop": ["image", "resolution", "origin"],
}


@st.composite
def _damaged_nav2(draw: st.DrawFn) -> tuple[str, bytes]:
    """An intact Nav2 map (YAML + P5 PGM) with zero, one or two damages applied."""
    w, h = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    free = draw(st.lists(st.sampled_from([254, 254, 254, 0, 205]), min_size=w * h,
                         max_size=w * h))  # fmt: skip
    kinds = draw(st.lists(st.sampled_from(sorted(_NAV2_DAMAGE)), max_size=2, unique=True))
    dmg = {k: draw(st.sampled_from(_NAV2_DAMAGE[k])) for k in kinds}
    magic = dmg.get("magic", "P5").encode()
    maxval = int(dmg.get("maxval", "255"))
    body = bytes(free)
    if dmg.get("pixels") == "missing":
        body = body[:-1]
    elif dmg.get("pixels") == "extra":
        body += b"\x00\x00\x00"
    pgm = _pgm(w, h, maxval, body, magic)
    if "truncate" in dmg:
        cut = len(pgm) - len(body)
        pgm = pgm[: draw(st.integers(0, cut - 1))] if dmg["truncate"] == "header" else pgm[:-1]
    keys = {
        "image": "map.pgm",
        "resolution": dmg.get("resolution", "0.5"),
        "origin": dmg.get("origin", "[0, 0, 0]"),
    }
    yaml_text = "".join(f"{k}: {v}\n" for k, v in keys.items() if k != dmg.get("drop"))
    yaml_text += dmg.get("thresholds", "") + "\n"
    return yaml_text, pgm


@FAST
@given(case=_damaged_nav2())
def test_damaged_nav2_maps(case: tuple[str, bytes], tmp_path_factory: Any) -> None:
    """A Nav2 YAML/PGM map with damaged header or values loads or is a LayoutError."""
    yaml_text, pgm = case
    folder = tmp_path_factory.mktemp("nav2")
    (folder / "map.pgm").write_bytes(pgm)
    path = folder / "map.yaml"
    path.write_text(yaml_text)
    try:
        layout = load_layout(str(path))
    except LayoutError:
        event("LayoutError")
        return
    event("layout")
    assert layout.grid.occupied.ndim == 2 and (~layout.grid.occupied).any()
    assert math.isfinite(layout.grid.resolution) and layout.grid.resolution > 0
    _try_env(str(path))


# ----------------------------------------------------------------------------- regressions
# Bugs the properties above found, each fixed; the tests keep them fixed.


def test_regression_huge_int_action_is_action_error() -> None:
    """``np.asarray([10**400, 0], float64)`` raises OverflowError, which _decode does not catch."""
    env = _fresh_env()
    with pytest.raises(ActionError):
        env.step({"robot_0": [10**400, 0], "robot_1": [0.0, 0.0]})


@pytest.mark.parametrize(
    "value",
    [
        np.array([0.5 + 1j, 0.0]),
        np.array(["1", "0"]),
        ["0.5", "0.1"],
        np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
    ],
    ids=["complex", "str-array", "str-list", "datetime64"],
)
def test_regression_non_numeric_dtypes_are_action_errors(value: Any) -> None:
    """The contract says a non-numeric action raises ActionError; these step instead."""
    env = _fresh_env()
    with pytest.raises(ActionError):
        env.step({"robot_0": value, "robot_1": [0.0, 0.0]})


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_regression_non_finite_reward_weights_are_config_errors(value: float) -> None:
    """``rewards.progress: .nan`` validates, then every reward is NaN."""
    with pytest.raises(ConfigError, match=r"rewards\.progress"):
        load_config({"rewards": {"progress": value}})


@pytest.mark.parametrize(
    "tasks",
    [
        {"starts": [(math.nan, 1.5, 0.0)]},
        {"starts": [(1.5, 1.5, math.inf)]},
        {"goals": [(math.nan, 1.5)]},
    ],
    ids=["start-nan", "start-theta-inf", "goal-nan"],
)
def test_regression_non_finite_tasks_are_clean_errors(tasks: dict[str, Any]) -> None:
    """Expected ConfigError (or TaskError at reset), got ``ValueError`` from int()/math."""
    with pytest.raises((ConfigError, TaskError)):
        env = acodwa_env.parallel_env(layout=SMALL, n_robots=1, tasks=tasks)
        env.reset(seed=0)


def test_regression_undecodable_config_and_override(tmp_path: Path) -> None:
    """A non-UTF-8 config file and an override with broken YAML must be ConfigError."""
    p = _write(tmp_path / "bin.yaml", b"\xff\xfe n_robots: 3")
    with pytest.raises(ConfigError):
        load_config(p)
    with pytest.raises(ConfigError, match="n_robots"):
        load_config(None, ["n_robots=[1"])


@pytest.mark.parametrize("suffix", [".txt", ".map", ".yaml", "dir"])
def test_regression_unreadable_layout_files(tmp_path: Path, suffix: str) -> None:
    """Non-UTF-8 bytes or a directory instead of a map file must be LayoutError."""
    if suffix == "dir":
        path = tmp_path / "m.map"
        path.mkdir()
    else:
        path = _write(tmp_path / f"m{suffix}", b"type octile\nheight 1\nwidth 2\nmap\n\xff\xff\n")
    with pytest.raises(LayoutError):
        load_layout(str(path))


def test_regression_negative_movingai_height(tmp_path: Path) -> None:
    """``height -1`` over three rows loads a 2-row map instead of raising LayoutError."""
    path = _write(tmp_path / "m.map", "type octile\nheight -1\nwidth 3\nmap\n...\n...\n...\n")
    with pytest.raises(LayoutError):
        load_layout(str(path))


_NAV2_BUGS = {
    "resolution-str": ("resolution: abc\norigin: [0, 0, 0]\n", b"P5\n3 2\n255\n" + b"\xfe" * 6),
    "resolution-list": ("resolution: [1]\norigin: [0, 0, 0]\n", b"P5\n3 2\n255\n" + b"\xfe" * 6),
    "origin-str": ("resolution: 1\norigin: [a, 0, 0]\n", b"P5\n3 2\n255\n" + b"\xfe" * 6),
    "origin-nan": ("resolution: 1\norigin: [.nan, 0, 0]\n", b"P5\n3 2\n255\n" + b"\xfe" * 6),
    "negate-str": ("resolution: 1\norigin: [0, 0, 0]\nnegate: maybe\n", b"P5\n1 1\n255\n\xfe"),
    "thresh-str": ("resolution: 1\norigin: [0, 0, 0]\nfree_thresh: x\n", b"P5\n1 1\n255\n\xfe"),
    "pgm-neg-dims": ("resolution: 1\norigin: [0, 0, 0]\n", b"P5\n-2 -2\n255\n" + b"\xfe" * 4),
    "pgm-p2-text": ("resolution: 1\norigin: [0, 0, 0]\n", b"P2\n2 2\n255\n1 x 3 4\n"),
}


@pytest.mark.parametrize("case", list(_NAV2_BUGS), ids=list(_NAV2_BUGS))
def test_regression_damaged_nav2_values(tmp_path: Path, case: str) -> None:
    """Non-numeric YAML values and broken PGM headers must be LayoutError naming the file."""
    yaml_text, pgm = _NAV2_BUGS[case]
    (tmp_path / "map.pgm").write_bytes(pgm)
    path = _write(tmp_path / "map.yaml", "image: map.pgm\n" + yaml_text)
    with pytest.raises(LayoutError):
        load_layout(str(path))
