"""Provenance: run folders record the code that made them; resumes and reports check it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from conftest import ROOT, load_script

from acodwa_env.layouts.generator import EVALUATION_SEEDS
from baselines.evaluate import main
from baselines.evaluation import EvaluationError, load_experiment, run_experiment
from baselines.evaluation import report as rep
from baselines.evaluation.experiment import scenario_configs

RANDOM = "acodwa_env.policy:RandomPolicy"


pr = load_script("paper_results")


def tiny(tmp_path: Path):
    env = {"layout": "open_10x10", "n_robots": 1, "max_cycles": 20}
    return load_experiment(
        {
            "name": "tiny",
            "scenarios": {"open": {"env": env}},
            "policies": [{"spec": RANDOM, "label": "aco_dwa"}],
            "seeds": [1000],
            "output": str(tmp_path / "run"),
            "plots": False,
        }
    )[0]


def other_code(monkeypatch):
    """Pretends the baselines package changed since the run."""
    real = rep.source_digest()
    fake = {"digest": "0" * 16, "packages": real["packages"] | {"baselines": "f" * 16}}
    monkeypatch.setattr(rep, "source_digest", lambda *a, **k: fake)


def test_source_digest_covers_the_code_packages(tmp_path):
    d = rep.source_digest()
    assert set(d["packages"]) == {"acodwa_env", "baselines", "agents"}
    assert all(len(h) == 16 for h in d["packages"].values())
    assert rep.source_digest() == d  # stable
    assert rep.source_digest(("no_such_package_xyz",))["packages"] == {
        "no_such_package_xyz": "missing"
    }


def test_metadata_and_summary_name_the_code(tmp_path):
    run_experiment(tiny(tmp_path), progress=False)
    folder = tmp_path / "run"
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["code"] == rep.source_digest()
    assert meta["runs"][0]["code"] == meta["code"]
    head = rep.git_state(ROOT)
    assert meta["git"]["commit"] == head["commit"] and meta["git"]["dirty"] == head["dirty"]
    md = (folder / "summary.md").read_text()
    assert f"commit {head['commit']}" in md and meta["code"]["digest"] in md
    assert rep.code_changes(meta, rep.source_digest()) == []


def test_resume_refuses_results_of_other_code(tmp_path, monkeypatch, capsys):
    exp = tiny(tmp_path)
    run_experiment(exp, progress=False)
    original = rep.source_digest()["digest"]
    other_code(monkeypatch)
    with pytest.raises(EvaluationError, match=r"made by other code \(changed: baselines\)"):
        run_experiment(exp, resume=True, progress=False)
    # with a damaged metadata.json rebuilt by --repair, the index still names each episode's code
    meta_path = tmp_path / "run" / "metadata.json"
    saved = meta_path.read_text()
    meta_path.write_text(saved[: len(saved) // 2])
    with pytest.raises(EvaluationError, match="source digest of stored episodes"):
        run_experiment(exp, resume=True, repair=True, progress=False)
    meta_path.write_text(saved)
    # the CLI: a one-line error and exit status 2, then --allow-code-change goes on
    yaml_path = tmp_path / "exp.yaml"
    yaml_path.write_text(json.dumps(exp.model_dump(mode="json") | {"seeds": [1000, 1001]}))
    assert main([str(yaml_path), "--resume", "--no-progress"]) == 2
    assert "--allow-code-change" in capsys.readouterr().err
    assert main([str(yaml_path), "--resume", "--allow-code-change", "--no-progress"]) == 0
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["code"]["digest"] == original  # the folder's first code, and every run's
    assert [r["code"]["digest"] for r in meta["runs"]] == [original, "0" * 16]


def test_report_refuses_or_marks_a_run_of_other_code(tmp_path, monkeypatch, capsys):
    run_experiment(tiny(tmp_path), progress=False)
    folder = tmp_path / "run"
    assert "same source digest" in pr.build(folder)
    other_code(monkeypatch)
    assert pr.main([str(folder)]) == 2
    assert "differs from this checkout (baselines)" in capsys.readouterr().err
    text = pr.build(folder, allow_stale=True)
    assert text.startswith("# Results: our measurements beside the paper's (STALE: made by ")
    assert "its code differs in baselines" in text
    # a folder from before source digests were recorded cannot be vouched for either
    meta = json.loads((folder / "metadata.json").read_text())
    assert rep.code_changes({"runs": [{}]}, meta["code"]) == ["unknown (no source digest)"]


def test_suites_use_evaluation_seeds_only():
    tuning = set(range(1000)) | set(range(10_000, 30_000))
    for name in ("paper", "generalization"):
        exp, path = load_experiment(ROOT / "configs" / "experiments" / f"{name}.yaml")
        envs = scenario_configs(exp, path)
        for sc in exp.scenarios:
            seeds = exp.seed_list(sc)
            assert seeds and not set(seeds) & tuning, (name, sc)
            assert all(1000 <= s < 10_000 for s in seeds)
        if name == "paper":
            assert envs["corner"].tasks.starts == [(0.5, 0.5, 0.0)]
            assert envs["random"].tasks.starts is None and len(exp.seed_list("random")) >= 50
            assert {envs[f"handling{n}"].n_robots for n in (4, 8, 16)} == {4, 8, 16}
        else:
            layouts = {c.layout for c in envs.values()}
            assert {"warehouse-10-20-10-2-1", "warehouse-10-20-10-2-2"} <= layouts
            generated = {int(x.split(":")[1]) for x in layouts if x.startswith("generated:")}
            assert generated and generated <= set(EVALUATION_SEEDS), generated


def test_the_navigation_suite_covers_the_maps_and_tasks_it_promises():
    exp, path = load_experiment(ROOT / "configs" / "experiments" / "navigation.yaml")
    envs = scenario_configs(exp, path)
    single = [sc for sc in exp.scenarios if envs[sc].n_robots == 1]
    assert sum(len(exp.seed_list(sc)) for sc in single) >= 200
    layouts = {envs[sc].layout for sc in single}
    generated = {int(x.split(":")[1]) for x in layouts if x.startswith("generated:")}
    assert len(generated) >= 10 and generated <= set(EVALUATION_SEEDS)
    assert {"paper_30x30", "warehouse-10-20-10-2-1", "warehouse-10-20-10-2-2"} <= layouts
    assert {envs[sc].n_robots for sc in exp.scenarios} == {1, 8, 16}
    for sc in exp.scenarios:
        assert all(1000 <= s < 10_000 for s in exp.seed_list(sc)), sc
    # its layout seeds are used by no other experiment file
    others = set()
    for f in (ROOT / "configs" / "experiments").glob("*.yaml"):
        if f.stem != "navigation":
            others |= set(re.findall(r"generated:(\d+)", f.read_text()))
    assert not {str(k) for k in generated} & others
    labels = [p.name for p in exp.policies]
    assert {"aco_dwa", "aco_dwa_fixed", "astar_dwa", "aco", "ga", "dwa"} <= set(labels)


def test_the_navigation_report_checks_what_it_prints(tmp_path, capsys):
    from baselines.evaluation.recorder import COLUMNS, rows_to_csv

    nav = load_script("navigation_report")

    def row(scenario, policy, seed, robot, n, success, static=0, rr=0, stall=0.0):
        r = dict.fromkeys(COLUMNS, "")
        r.update(scenario=scenario, policy=policy, seed=seed, robot=robot, n_robots=n,
                 status="ok", success=int(success), collisions_static=static,
                 collisions_robot=rr, collisions_obstacle=0, longest_stall=stall)  # fmt: skip
        return r

    rows = [row("gen1008_single", "aco", s, "robot_0", 1, True) for s in range(100)]
    rows += [row("gen1008_single", "aco_dwa", s, "robot_0", 1, s != 0, stall=25.0 * (s == 0))
             for s in range(100)]  # fmt: skip
    rows += [row("paper_r8", "aco_dwa", 1000, f"robot_{i}", 8, True, rr=int(i == 0))
             for i in range(8)]  # fmt: skip
    header = rows_to_csv([dict(zip(COLUMNS, COLUMNS, strict=True))], COLUMNS)
    (tmp_path / "results.csv").write_bytes(header + rows_to_csv(rows, COLUMNS))
    assert nav.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| aco | all | 100 | 1.000 | 1.000 | 0.0 |" in out
    assert "aco: one robot: success 1.000 >= 0.99: **met**" in out
    assert "aco_dwa: one robot: success 0.990 >= 0.99: **met**" in out
    assert "aco_dwa: fleets: robot-robot 0.125 <= 0.05: **not met**" in out
    assert "aco_dwa: fleets: shelf/wall 0.000 <= 0.02: **met**" in out
