"""Interval estimates, paired tests, Holm's correction, and the generated verdicts of the report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, load_script

from baselines.evaluation import report as rep
from baselines.evaluation import statistics as st
from baselines.evaluation.recorder import COLUMNS, read_csv_rows, rows_to_csv

pr = load_script("paper_results")


# ---------------------------------------------------------------- estimates
def test_iqm_trims_a_quarter_at_each_end():
    assert st.iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert st.iqm([0, 0, 0, 100]) == pytest.approx(0.0)  # one outlier does not move it


def test_stratified_bootstrap_keeps_each_stratum_size():
    zeros, ones = np.zeros(10), np.ones(10)
    est = st.stratified_bootstrap([zeros, ones])
    # every stratified resample holds 10 zeros and 10 ones: the mean is always 0.5
    assert (est.point, est.low, est.high, est.n) == (0.5, 0.5, 0.5, 20)
    pooled = st.stratified_bootstrap([np.concatenate([zeros, ones])])
    assert pooled.low < 0.4 and pooled.high > 0.6
    assert st.stratified_bootstrap([[np.nan, 3.0]]).text() == "3"  # one value: no interval
    assert st.stratified_bootstrap([[]]).n == 0
    with pytest.raises(ValueError, match="statistic"):
        st.stratified_bootstrap([[1.0, 2.0]], "median")


def test_bootstrap_interval_covers_the_true_mean_about_95_percent():
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(200):
        x = rng.exponential(2.0, size=40)
        est = st.stratified_bootstrap([x], rng=rng, n_resamples=500)
        hits += est.low <= 2.0 <= est.high
    assert 0.85 <= hits / 200 <= 0.99


# ---------------------------------------------------------------- paired tests
def test_paired_permutation_p_exact_and_monte_carlo():
    assert st.paired_permutation_p([1.0, 1.0, 1.0, 1.0]) == pytest.approx(2 / 16)
    assert st.paired_permutation_p([0.0, 0.0]) == 1.0
    assert math.isnan(st.paired_permutation_p([]))
    # beyond exact enumeration: no random flip beats all-positive differences
    assert st.paired_permutation_p(np.ones(30), n_permutations=999) == pytest.approx(1 / 1000)
    # symmetric differences: nothing to see
    assert st.paired_permutation_p([1.0, -1.0, 2.0, -2.0, 0.5, -0.5]) == 1.0


def test_holm_adjusts_step_down_and_skips_nan():
    adj = st.holm([0.01, 0.04, 0.03, 0.005, np.nan])
    np.testing.assert_allclose(adj[:4], [0.03, 0.06, 0.06, 0.02])
    assert math.isnan(adj[4])
    assert st.holm([0.9, 0.8]).tolist() == [1.0, 1.0]  # 2 x 0.8, capped at 1; monotone


def test_comparison_text_states_the_correction():
    means = {
        ("s", "a"): {"m": {k: 1.0 + 0.01 * k for k in range(20)}},
        ("s", "b"): {"m": {k: 2.0 for k in range(20)}},
    }
    (res,) = st.compare_family(means, [st.Comparison("m", "a", "b", ("s",), -1)])
    assert res.significant and res.verdict == "supported" and res.family_size == 1
    assert "significant after Holm over 1 comparisons, p = " in res.text()
    assert res.difference.high < 0


# ---------------------------------------------------------------- the report on synthetic runs
POLICIES = ("aco_dwa", "aco_dwa_fixed", "aco", "ga", "astar_dwa", "ppo_dwa")


SCENARIOS = ("corner", "random", "handling4", "handling8", "handling16")
RATES = {"collisions_robot": 6.0, "collisions_static": 1.0, "tasks_completed": 4.0,
         "turns": 10.0, "plan_turns": 15.0}  # fmt: skip


def synthetic_episodes(rng: np.random.Generator, effects: dict, n_seeds: int = 20) -> dict:
    """(scenario, policy) -> column -> per-seed counts: Poisson around a per-seed difficulty
    shared by all policies (the pairing), times ``effects[(policy, column)]``."""
    out = {}
    for sc in SCENARIOS:
        difficulty = rng.gamma(4.0, 0.25, size=n_seeds)
        for pol in POLICIES:
            out[(sc, pol)] = {
                c: rng.poisson(base * difficulty * effects.get((pol, c), 1.0))
                for c, base in RATES.items()
            }
    return out


def synthetic_rows(episodes: dict) -> list[dict]:
    """The episodes as results rows of one robot each (strings, as read from the CSV)."""
    rows = []
    for (sc, pol), cols in episodes.items():
        for i in range(len(cols["turns"])):
            r = {"scenario": sc, "policy": pol, "seed": 1000 + i, "robot": "robot_0"}
            r |= {c: int(v[i]) for c, v in cols.items()}
            r["collisions_total"] = r["collisions_robot"] + r["collisions_static"]
            r |= {"status": "ok", "success": 1, "path_length_total": 20.0, "robot_time": 30.0}
            rows.append({k: str(v) for k, v in r.items()})
    return rows


def synthetic_means(episodes: dict) -> dict:
    """What ``report.episode_means`` makes of :func:`synthetic_rows` (one robot per episode),
    built directly: the many-draws test would spend its time parsing strings."""
    out = {}
    for key, cols in episodes.items():
        total = cols["collisions_robot"] + cols["collisions_static"]
        tasks = np.where(cols["tasks_completed"] > 0, cols["tasks_completed"], np.nan)
        values = {c: v.astype(float) for c, v in cols.items()} | {
            "collisions_total": total.astype(float),
            "events_per_task": total / tasks,
            "robot_events_per_task": cols["collisions_robot"] / tasks,
        }
        out[key] = {c: dict(enumerate(v.tolist(), 1000)) for c, v in values.items()}
    return out


def _run_folder(tmp_path: Path, rows: list[dict], code: dict) -> Path:
    folder = tmp_path / "run"
    folder.mkdir()
    header = {c: c for c in COLUMNS}
    (folder / "results.csv").write_bytes(rows_to_csv([header, *rows], COLUMNS))
    meta = {"code": code, "git": rep.git_state(ROOT), "machine": {"cpu_count": 2}, "runs": []}
    (folder / "metadata.json").write_text(json.dumps(meta))
    return folder


def test_report_flags_real_effects_and_not_null_ones(tmp_path):
    effects = {("aco_dwa", "collisions_robot"): 0.2, ("aco_dwa", "turns"): 0.5}
    episodes = synthetic_episodes(np.random.default_rng(7), effects)
    rows = synthetic_rows(episodes)
    folder = _run_folder(tmp_path, rows, rep.source_digest())
    csv_rows = read_csv_rows(folder / "results.csv")
    assert len(csv_rows) == len(rows)
    # the shortcut of the many-draws test computes what the report computes from the CSV
    direct, parsed = synthetic_means(episodes), rep.episode_means(csv_rows)
    for key, cols in direct.items():
        for col, per_seed in cols.items():
            np.testing.assert_allclose(list(per_seed.values()), list(parsed[key][col].values()))
    text = pr.build(folder)

    def claim(start: str) -> str:
        (line,) = [x for x in text.splitlines() if x.startswith("- " + start)]
        return line

    robot = claim("ACO-DWA has fewer robot-robot collisions than ACO and GA")
    assert "supported**" in robot and "(significant after Holm over 34 comparisons" in robot
    raw = [x for x in text.splitlines() if x.startswith("  - collisions_robot, handling")]
    raw = [x for x in raw if "aco_dwa − aco =" in x or "aco_dwa − ga =" in x]
    assert len(raw) == 6 and all("; significant after Holm over 34" in x for x in raw)
    # fewer trajectory turns, the same plan grid turns: half of the turn comparisons
    turns = claim("ACO-DWA makes fewer turns than GA")
    assert "**partly supported**: 2 of 4 comparisons" in turns
    # ppo_dwa and aco_dwa_fixed are drawn from the same distribution
    assert "**not shown**" in claim("(not in the paper) learned weights (ppo_dwa)")
    assert "‡ Trajectory turns: moves under 1 cm dropped" in text
    assert "same source digest" in text and "STALE" not in text


def test_null_effects_are_flagged_at_most_at_the_stated_rate():
    """200 synthetic runs without any effect: Holm keeps the family-wise error <= 5 %."""
    rng = np.random.default_rng(2024)
    draws, any_holm, any_raw = 200, 0, 0
    for _ in range(draws):
        means = synthetic_means(synthetic_episodes(rng, {}))
        results = [
            r
            for _, rs in pr.evaluate_claims(
                means, n_resamples=50, n_permutations=400, seed=int(rng.integers(1 << 31))
            )
            for r in rs
        ]
        any_holm += any(r.significant for r in results)
        any_raw += any(r.p_value <= st.ALPHA for r in results)
    margin = 2.33 * math.sqrt(st.ALPHA * (1 - st.ALPHA) / draws)  # one-sided 99 % binomial
    assert any_holm / draws <= st.ALPHA + margin
    # without the correction the same family would cry wolf far more often
    assert any_raw / draws > 3 * st.ALPHA


def test_generalization_section_pools_scenarios_and_flags_the_real_effect(tmp_path):
    effects = {("aco_dwa", "collisions_robot"): 0.2}
    episodes = synthetic_episodes(np.random.default_rng(11), effects)
    names = {"corner": "gen1000_single", "random": "wh1_single", "handling4": "gen1006_fleet4",
             "handling8": "wh1_fleet4"}  # fmt: skip
    renamed = {(names[sc], p): v for (sc, p), v in episodes.items() if sc in names}
    folder = _run_folder(tmp_path, synthetic_rows(renamed), rep.source_digest())
    text = pr.build_generalization(folder)
    assert "## gen1000_single: one robot, random pairs" in text
    assert "## wh1_fleet4: handling fleet with workers" in text
    (robot,) = [x for x in text.splitlines() if "fewer robot-robot contacts per task" in x]
    assert "supported**" in robot and "Holm over 9 comparisons" in robot
    pooled = [x for x in text.splitlines() if "robot_events_per_task, gen1006_fleet4, wh1" in x]
    assert len(pooled) == 3
    # every policy succeeds in every synthetic episode: no success difference to flag
    (success,) = [x for x in text.splitlines() if "reaches the goal more often" in x]
    assert "**not shown**" in success
