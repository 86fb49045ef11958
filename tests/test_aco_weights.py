from __future__ import annotations

import math

import numpy as np
import pytest
from test_dwa import make_context, open_context, scan_for

from acodwa_env.errors import ConfigError
from acodwa_env.kinematics import DriveLimits
from acodwa_env.layouts import load_layout
from baselines.local_controllers.aco_weights import (
    TERMS,
    W_CAUTION,
    W_OPEN,
    GapPheromoneWeights,
    blend_weights,
    dynamic_pheromone,
    is_passable,
    obstacle_pair_distance,
    pass_through_index,
)
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.scan import (
    cluster_obstacles,
    process_scan,
    static_distance_field,
    synthetic_scan,
)


def test_eq19_law_of_cosines_oracles():
    assert obstacle_pair_distance(2.0, 2.0, 0.3, 0.3) == pytest.approx(0.0)
    assert obstacle_pair_distance(3.0, 4.0, 0.0, math.pi / 2) == pytest.approx(5.0)
    assert obstacle_pair_distance(2.0, 2.0, 0.0, math.radians(30)) == pytest.approx(1.035, abs=1e-3)


def test_eq20_pass_through_index_and_eq21():
    lim = DriveLimits()
    assert pass_through_index(0.0, lim) == pytest.approx(0.8)
    assert 0.3 * pass_through_index(0.0, lim) == pytest.approx(0.24)
    assert pass_through_index(math.pi / 2, lim) == pytest.approx(1.177, abs=1e-3)
    assert pass_through_index(math.pi, lim) == pytest.approx(1.554, abs=1e-3)
    # a 1 m aisle (ĝ = 0.5 m) passes head-on; a 0.7 m gap does not
    assert is_passable(1.0 - 0.5, pass_through_index(0.0, lim))
    assert not is_passable(0.7 - 0.5, pass_through_index(0.0, lim))


def test_eq22_guarded_is_monotone_and_bounded():
    g = np.linspace(-0.5, 3.0, 400)
    s_min, s_max = 0.24, 0.466
    d = dynamic_pheromone(g, s_min, s_max, delta=0.75)
    assert np.all(np.diff(d) <= 1e-12)
    assert d.min() >= -1.0 and d.max() <= 1.0
    assert dynamic_pheromone(0.1, s_min, s_max, 0.75) == 1.0  # below s_min: the guard
    assert dynamic_pheromone(s_max, s_min, s_max, 0.75) == pytest.approx(0.0)
    assert dynamic_pheromone(0.40, s_min, s_max, 0.75) == pytest.approx(0.41, abs=0.01)
    assert dynamic_pheromone(1.0, s_min, s_max, 0.75) == pytest.approx(-0.70, abs=0.01)
    # δ <= ε: the printed branch gives caution for every gap; sign_consistent keeps the sign
    assert dynamic_pheromone(1.0, s_min, s_max, 0.0) > 0
    assert dynamic_pheromone(1.0, s_min, s_max, 0.0, mode="sign_consistent") < 0
    with pytest.raises(ConfigError, match="eq22_mode"):
        dynamic_pheromone(1.0, s_min, s_max, 0.0, mode="bogus")


def test_weights_blend_oracles():
    for z in np.linspace(0, 1, 11):
        assert sum(blend_weights(z)) == pytest.approx(1.0)
    assert blend_weights(0.0) == pytest.approx(W_OPEN)
    assert blend_weights(1.0) == pytest.approx(W_CAUTION)


def _dense_context():
    occ = np.zeros((12, 12), dtype=bool)
    occ[7:12, 4:6] = True  # two shelf blocks with a 1 m aisle between them, ahead
    occ[0:6, 4:6] = True
    occ[9, 0:3] = True  # a third obstacle on the left makes the area dense (K >= 3)
    return make_context(occ, start=(2.5, 6.5, 0.0), goal=(11.5, 6.5))


def _step(adapter, ctx, pose, velocity=(1.5, 0.0), target=(8.0, 6.5)):
    dwa = DynamicWindowController(weight_adapter=adapter)
    dwa.reset(ctx) if adapter.grid is None else None
    if adapter.grid is None:
        adapter.reset(ctx)
    dwa.limits, dwa.field = ctx.robot.limits, adapter_field(ctx)
    return dwa.compute(pose, velocity, target, scan_for(ctx, pose, rng=5.0))


def adapter_field(ctx):
    from baselines.local_controllers.scan import static_distance_field

    return static_distance_field(ctx.layout.grid)


def test_open_area_keeps_open_weights():
    ctx = open_context()
    adapter = GapPheromoneWeights()
    d = _step(adapter, ctx, (5.0, 5.0, 0.0), target=(15.0, 5.0))
    assert not adapter.dense and adapter.k < 3
    assert d.weights == pytest.approx(dict(zip(TERMS, W_OPEN, strict=True)))


def test_dense_area_adapts_weights_and_pheromone_persists():
    ctx = _dense_context()
    adapter = GapPheromoneWeights()
    adapter.reset(ctx)
    pose = (2.5, 6.5, 0.0)
    d = _step(adapter, ctx, pose)
    assert adapter.dense and adapter.k >= 3
    assert adapter.gaps and all(g.key[0] != g.key[1] for g in adapter.gaps)
    assert sum(d.weights.values()) == pytest.approx(1.0)
    assert 0.0 <= adapter.zeta <= 1.0
    tau_first = dict(adapter.pheromone)
    assert tau_first  # gap pheromones exist, keyed by shelf-block identities
    assert all(k[0][0] in ("shelf", "wall") for k in tau_first)
    for _ in range(5):
        _step(adapter, ctx, pose)
    crossed = [k for k in tau_first if adapter.pheromone[k] != tau_first[k]]
    assert crossed, "ants crossing a gap must change its pheromone across steps"
    # a tight gap (1 m aisle, ĝ = 0.5 m) accumulates caution above τ0
    assert max(adapter.pheromone.values()) > 0.5 or min(adapter.pheromone.values()) < 0.5


def test_weights_change_only_in_dense_areas():
    adapter = GapPheromoneWeights()
    ctx = _dense_context()
    adapter.reset(ctx)
    _step(adapter, ctx, (2.5, 6.5, 0.0))
    assert adapter.dense
    ctx_open = open_context()
    adapter.grid = ctx_open.layout.grid
    d = _step(adapter, ctx_open, (5.0, 5.0, 0.0), target=(15.0, 5.0))
    assert not adapter.dense
    assert d.weights == pytest.approx(dict(zip(TERMS, W_OPEN, strict=True)))


def test_hard_gap_filter_and_config_errors():
    ctx = _dense_context()
    adapter = GapPheromoneWeights(hard_gap_filter=True)
    adapter.reset(ctx)
    d = _step(adapter, ctx, (2.5, 6.5, 0.0))
    assert d.n_admissible > 0
    with pytest.raises(ConfigError):
        GapPheromoneWeights(eq22_mode="x")
    with pytest.raises(ConfigError):
        GapPheromoneWeights(w_open=(1.0, 0.0))
    with pytest.raises(ConfigError):
        GapPheromoneWeights(rho_g=0.0)


def test_deterministic():
    ctx = _dense_context()
    out = []
    for _ in range(2):
        a = GapPheromoneWeights()
        a.reset(ctx)
        for _ in range(3):
            d = _step(a, ctx, (2.5, 6.5, 0.0))
        out.append((d.v, d.w, dict(a.pheromone)))
    assert out[0] == out[1]


@pytest.mark.parametrize("fov", [math.pi, 2 * math.pi])
def test_cluster_kernel_matches_python_reference(fov):
    """The numba clustering gives the same obstacles as the readable Python version."""
    grid = load_layout("paper_30x30").grid
    field = static_distance_field(grid)
    rng = np.random.default_rng(0)
    angles = np.linspace(-math.pi, math.pi, 64, endpoint=False)
    n_checked = 0
    for _ in range(60):
        free = grid.free_cells()
        cx, cy = free[rng.integers(len(free))]
        pose = (cx + rng.uniform(0.1, 0.9), cy + rng.uniform(0.1, 0.9), rng.uniform(-3, 3))
        circles = [
            (pose[0] + rng.uniform(-2.5, 2.5), pose[1] + rng.uniform(-2.5, 2.5), 0.3)
            for _ in range(rng.integers(0, 4))
        ]
        ranges = synthetic_scan(grid, pose, angles, 5.0, circles or None)
        scan = process_scan(ranges, angles, pose, 5.0, field)
        for sensing in (3.0, 5.0):
            a = cluster_obstacles(scan, grid, sensing_range=sensing, fov=fov, backend="numba")
            b = cluster_obstacles(scan, grid, sensing_range=sensing, fov=fov, backend="python")
            assert len(a) == len(b)
            for oa, ob in zip(a, b, strict=True):
                assert oa.identity == ob.identity and oa.static == ob.static
                assert oa.distance == ob.distance and oa.bearing == ob.bearing
                np.testing.assert_array_equal(oa.rays, ob.rays)
                np.testing.assert_array_equal(oa.point, ob.point)
            n_checked += len(a)
    assert n_checked > 200
    with pytest.raises(ConfigError, match="backend"):
        cluster_obstacles(scan, grid, backend="fortran")
