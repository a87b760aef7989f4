"""The findings study's issue 25 parts: the trap's landscape, the timeout costs compared per run, the report."""
import argparse
import json
from typing import Any

import numpy as np
import pytest

from flock_studies.findings_timeout import compare_costs, paper_cost_rows, timeout_lines
from flock_studies.findings_trap import TRAP_SET, trap_landscape, trap_lines
from flocking_core.ld.params import DEFAULT_GRIDS
from flocking_core.optimize.experiment_file import experiment_from_dict
from flocking_core.optimize.runner import run_experiment

GRIDS = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}
TINY: dict[str, Any] = {
    "name": "tinydtg", "seed": 3, "runs": 1, "timeout": 40.0,
    "optimizer": {"cycles": 1, "epsilon": 3, "max_iterations": 4, "eval_trials": 3},
    "conditions": [{"name": "Obs2F", "world": "obs2", "theta": "F"}],
    "grids": {"V": [0.1, 0.3], "N": [2, 6], "C": [0.7], "M": [2.0], "K0": [0.05], "K1": [1.0], "K2": [0.5],
              "P": [1.0]},
    "task": {"timeout_cost": "distance_to_goal"},
}


def row(run: int, cost: float, trials: int, completed: float = 1.0) -> dict[str, Any]:
    return {"run": run, "cost": cost, "completed": completed, "trials": trials, "escapes": 0,
            "trapped": completed == 0.0}


def test_costs_are_compared_per_run_on_the_runs_every_method_has():
    paper = {0: row(0, 21.3, 6000, 0.0), 1: row(1, 6.0, 12000), 2: row(2, 6.2, 12100)}
    escape = {0: row(0, 6.4, 11800), 1: row(1, 6.0, 12000), 2: row(2, 6.2, 12100)}
    new = {0: row(0, 6.1, 12500), 1: row(1, 6.1, 12200), 3: row(3, 5.0, 1)}
    cmp = compare_costs({"paper": paper, "escape": escape, "distance_to_goal": new})
    assert cmp["runs"] == [0, 1]  # run 2 has no new-cost run, run 3 no paper run
    assert cmp["summary"]["paper"]["trapped"] == [0] and cmp["summary"]["distance_to_goal"]["trapped"] == []
    d, lo, hi = cmp["paired"]["paper"]["cost_diff"]
    assert d == pytest.approx(np.mean([6.1 - 21.3, 6.1 - 6.0]))
    assert cmp["paired"]["paper"]["untrapped_runs"] == 1 and cmp["paired"]["paper"]["cost_diff_untrapped"] is None
    text = "\n".join(timeout_lines(cmp, "Obs2F"))
    assert "1/2 (0)" in text and "distance_to_goal - paper" in text


def test_trap_landscape_scores_every_one_parameter_neighbour_on_common_seeds():
    land = trap_landscape(at_set=2, per_neighbour=1, timeout=20.0)
    rows = land["rows"]
    assert len(rows) == 2 + 47  # the set twice (all seeds, the neighbours' seeds), 55 grid points - 8
    assert {r["param"] for r in rows[2:]} == set(TRAP_SET)
    assert all(r["trials"] == 1 and r["completed"] == 0.0 for r in rows[2:])  # 20 s: nothing reaches B
    assert all(r["C_new"] > r["C"] for r in rows)  # timed out: the remaining distance is charged
    text = "\n".join(trap_lines(land))
    assert "47 one-parameter grid neighbours" in text


def test_the_report_compares_a_distance_to_goal_store_with_earlier_rows(tmp_path):
    from flock_studies.findings_study import write_findings

    exp = experiment_from_dict(TINY, source="tiny.yaml", yaml_text=repr(TINY))
    db = str(tmp_path / "dtg.sqlite")
    run_experiment(exp, db)
    mine = paper_cost_rows(db, "tinydtg", "Obs2F")[0]
    assert mine["cost"] <= mine["cost_own"]  # the paper's eq. 1 never exceeds the charged cost
    earlier = {"escape_Obs2F": {"rows": [{"paper": row(0, 21.3, 600, 0.0), "escape": row(0, 6.4, 700)}]}}
    (tmp_path / "earlier.json").write_text(json.dumps(earlier))
    args = argparse.Namespace(out=str(tmp_path / "out"), db=None, experiment="findings30", runs=[10], escape_db=None,
                              escape_experiment="escape30", profiles=None, races=None, variant=None, trap=None,
                              trap_db=None, trap_run=0, timeout_db=(db, "tinydtg"),
                              earlier=str(tmp_path / "earlier.json"), report="issue25")
    assert write_findings(args) == 0
    data = json.loads((tmp_path / "out" / "issue25.json").read_text())
    assert data["timeout_cost_Obs2F"]["runs"] == [0]
    assert set(data["timeout_cost_Obs2F"]["summary"]) == {"paper", "escape", "distance_to_goal"}
    assert "task.timeout_cost: distance_to_goal" in (tmp_path / "out" / "issue25.md").read_text()


def test_profile_shifts_are_holm_adjusted_over_the_failure_shifts_only():
    from flock_studies.findings_report import profile_table

    rows = []
    for label, best in (("P obs2 NF", 2), ("P obs2 F", 4), ("P deep NF", 3)):
        for s in range(4):
            for k in range(7):
                cost = abs(k - best - (s % 2)) + 1.0  # the best point per set: best or best + 1
                rows.append({"label": label, "set": s, "point": k, "T": 30.0 * cost, "D": 0.0, "I": 0.0,
                             "completed": True})
    lines = profile_table(rows, [("P obs2 NF", "P obs2 F"), ("P obs2 NF", "P deep NF")], GRIDS)
    assert "Holm p (4 failure-shift tests)" in lines[0]  # one pair x 4 weightings; the world pair is not tested
    world = [line for line in lines if line.startswith("| P obs2 NF -> P deep NF")]
    assert world and all("| - | - |" in line for line in world)


def test_several_profile_files_are_also_holm_adjusted_as_one_family(tmp_path):
    from flock_studies.findings_study import write_findings

    paths = []
    for name, shift in (("a", 2), ("b", 1)):
        rows = []
        for label, best in (("P obs2 NF", 2), ("P obs2 F", 2 + shift)):
            for s in range(5):
                for k in range(7):
                    cost = abs(k - best - (s % 2)) + 1.0
                    rows.append({"label": label, "set": s, "point": k, "T": 30.0 * cost, "D": 0.0, "I": 0.0,
                                 "completed": True})
        path = tmp_path / f"profiles_{name}.jsonl"
        path.write_text("".join(json.dumps(r) + "\n" for r in rows))
        paths.append(str(path))
    args = argparse.Namespace(out=str(tmp_path / "out"), db=None, experiment="findings30", runs=[10], escape_db=None,
                              escape_experiment="escape30", profiles=paths, races=None, variant=None, trap=None,
                              trap_db=None, trap_run=0, timeout_db=None, earlier=None, report="prof")
    assert write_findings(args) == 0
    joint = json.loads((tmp_path / "out" / "prof.json").read_text())["profile_shifts_joint_holm"]
    assert set(joint) == {"profiles_a.jsonl", "profiles_b.jsonl"}
    tests = [t for rows in joint.values() for t in rows]
    assert len(tests) == 8 and all(t["holm"] >= t["p"] for t in tests)  # 2 files x 4 weightings, one family
    assert "Holm p (8 failure-shift tests)" in (tmp_path / "out" / "prof.md").read_text()


def test_verify_re_simulates_stored_trials_and_names_one_that_differs(tmp_path):
    import sqlite3

    from flock_studies.findings_verify import main, verify_store

    exp = experiment_from_dict(TINY, source="tiny.yaml", yaml_text=repr(TINY))
    db = str(tmp_path / "dtg.sqlite")
    run_experiment(exp, db)
    got = verify_store(db, "tinydtg", 12, ["Obs2F"])
    assert got["checked"] == 12 and got["identical"] == 12
    with sqlite3.connect(db) as con:
        key = con.execute("SELECT key FROM trials ORDER BY key LIMIT 1").fetchone()[0]
        con.execute("UPDATE trials SET T = T + 0.1 WHERE key = ?", (key,))
    assert main([db, "tinydtg", "--sample", "1000"]) == 1
    assert verify_store(db, "tinydtg", 1000)["differing"] == [key]
    assert main([db, "nosuch"]) == 2
