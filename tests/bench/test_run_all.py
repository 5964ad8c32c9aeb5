"""bench/run_all.py: the study plan, the quick plan, the seeds' navigation summary, bad input."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from bench import navigation, run_all

ROOT = Path(__file__).resolve().parents[2]


def test_quick_plan_is_every_study_made_small():
    full, quick = run_all.studies([0, 1], 20, []), run_all.studies([0, 1], 20, [], quick=True)
    assert set(full) == set(quick) == {"navigation", "recognition", "scannet", "lifelong", "nr3d",
                                       "rooms"}
    assert len(quick["navigation"]) == 2 and "--house-ids" in quick["navigation"][0]
    nav = quick["navigation"][1]
    assert nav[nav.index("--tasks-per-house") + 1] == "3" and nav[nav.index("--seed") + 1] == "1"
    assert nav[nav.index("--stride") + 1] == "8" and "--stride" not in full["navigation"][0]
    assert quick["nr3d"][0][-2:] == ["--limit", "5"] and "--limit" not in full["nr3d"][0]
    life = quick["lifelong"][0]
    assert life[life.index("--db") + 1] == "{root}/navigation/seed0/db" and "--lifelong" in life
    # an explicit render setting wins over the quick one
    assert run_all.studies([0], 20, ["--stride", "2"], quick=True)["navigation"][0][-2:] == [
        "--stride", "2"]


def _write(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=navigation.FIELDS)
        w.writeheader()
        w.writerows({k: r.get(k, 0) for k in navigation.FIELDS} for r in rows)


def test_navigation_seeds_summary_by_hand(tmp_path):
    """Seed 3: two mixed tasks; the baseline solves one (path 10 m), HeroDB both (8 m and 6 m)
    with one failed push on the look-alike task; the ground truth is 9 m in place and 7.2 m
    with the obstacles moved on the task both solved. Seed 4 has no results."""
    def row(task, method, ok, pl, pushes=0, look=0):
        return {"house": 7, "category": "mixed", "task": task, "method": method, "success": ok,
                "path_length": pl, "nav_error": 0.5 if ok else 4.0, "spl": 0.5, "task_kind": "open",
                "failed_pushes": pushes, "lookalike": look, "oracle_length": 7.2,
                "static_length": 9.0}
    _write(tmp_path / "navigation" / "seed3" / "results.csv",
           [row(0, "baseline", 1, 10.0), row(0, "herodb", 1, 8.0),
            row(1, "baseline", 0, 3.0, look=1), row(1, "herodb", 1, 6.0, pushes=1, look=1)])
    text = run_all.navigation_seeds(tmp_path, [3, 4])
    assert "| 3 | mixed | 2 | 50.0 | 100.0 | 1.00 |" in text
    assert "| 3 | mixed | 1 | 10.00 | 8.00 | -20.0 % | 9.00 | 7.20 | -20.0 % |" in text
    assert "| 4 | (no results) |" in text
    assert (tmp_path / "navigation" / "summary.md").read_text() == text


def test_unknown_study_is_a_clear_error(tmp_path):
    out = subprocess.run([sys.executable, "bench/run_all.py", "--out", str(tmp_path / "o"),
                          "--only", "navigation", "tables"], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and "unknown studies tables" in out.stderr
    assert not (tmp_path / "o" / "navigation").exists()
