"""Regenerate every table and figure of docs/evaluation.md at the current commit.

    python bench/run_all.py --out runs/all [--seeds 0 1 2] [--only navigation scannet ...] [--quick]

Runs the studies one after another (each is heavy; the machine may be shared), each into
OUT/<study>/, and writes OUT/commit.txt with the commit and whether the tree was clean, so
every table can say where it came from; OUT/navigation/summary.md puts the seeds' navigation
tables side by side. A study that fails is reported and the others still run; the exit status
is non-zero if any failed. `--quick` is a smoke run of the same pipeline (two houses, three
tasks each, small frames, five Nr3D utterances, one house for recognition and room retrieval):
its numbers show that every study runs, not how well.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]


QUICK_RENDER = ["--width", "160", "--height", "120", "--stride", "8"]


def studies(seeds: list[int], tasks: int, render: list[str], quick: bool = False
            ) -> dict[str, list[list[str]]]:
    """study name -> the bench command lines (after `python`), `{out}` standing for its folder
    and `{root}` for the run's."""
    houses = ["--houses", "8", "--house-ids", "4", "7"] if quick else ["--houses", "8"]
    tasks = 3 if quick else tasks
    render = render or (QUICK_RENDER if quick else [])
    nav = [["bench/navigation.py", *houses, "--tasks-per-house", str(tasks), "--seed",
            str(s), "--out", f"{{out}}/seed{s}", *render] for s in seeds]
    return {
        "navigation": nav,
        "recognition": [["bench/recognition.py", "--houses", "1" if quick else "4", "--seed",
                         str(seeds[0]), "--out", "{out}", *render]],
        "scannet": [["bench/scannet_instances.py", "--out", "{out}"]],
        # the first seed's houses again, each house's tasks in sequence on one database
        "lifelong": [["bench/navigation.py", *houses, "--tasks-per-house", str(tasks),
                      "--seed", str(seeds[0]), "--lifelong", "--reuse", "--db",
                      f"{{root}}/navigation/seed{seeds[0]}/db", "--out", "{out}", *render]],
        "nr3d": [["bench/grounding_nr3d.py", "--out", "{out}", *(["--limit", "5"] if quick else [])]],
        "rooms": [["bench/room_retrieval.py", "--houses", "1" if quick else "6", "--seed",
                   str(seeds[0]), "--out", "{out}", *(["--stride", "12"] if quick else [])]],
    }


def navigation_seeds(root: Path, seeds: list[int]) -> str:
    """OUT/navigation/summary.md: per seed and house category, both methods' SR, failed pushes
    per look-alike task and the PL bound table row (bench/navigation.py's own summaries hold
    the rest)."""
    from bench import navigation     # here: `--help` and the other studies need none of it

    lines = ["# Navigation over seeds", "",
             "| Seed | Category | # Tasks | Baseline SR | HeroDB SR | HeroDB failed pushes / "
             "look-alike task |", "|---|---|---|---|---|---|"]
    bounds = []
    for seed in seeds:
        path = root / "navigation" / f"seed{seed}" / "results.csv"
        if not path.exists():
            lines.append(f"| {seed} | (no results) | | | | |")
            continue
        rows = navigation.read_results(path)
        for cat, s in navigation.summarise(rows, "category").items():
            here = [r for r in rows if r["category"] == cat and r["method"] == "herodb"]
            look = [int(r["failed_pushes"]) for r in here if int(r["lookalike"])]
            pushes = f"{sum(look) / len(look):.2f}" if look else "-"
            lines.append(f"| {seed} | {cat} | {len(here)} | {100 * s['baseline'].sr:.1f} | "
                         f"{100 * s['herodb'].sr:.1f} | {pushes} |")
            bounds.append(f"| {seed} " + navigation.pl_bound(rows, cat))
    lines += ["", "PL over the tasks both solved against the ground-truth bound:", "",
              "| Seed | Category | # Both solved | Baseline PL | HeroDB PL | HeroDB change | "
              "Ground truth in place | moved | Oracle bound |",
              "|---|---|---|---|---|---|---|---|---|", *bounds]
    text = "\n".join(lines) + "\n"
    (root / "navigation" / "summary.md").write_text(text)
    return text


def commit() -> str:
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    return head + (" (uncommitted changes)" if dirty else "")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--tasks-per-house", type=int, default=20)
    ap.add_argument("--only", nargs="+", default=None, help="run only these studies")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: every study, small (see the module doc)")
    ap.add_argument("--render", nargs=3, type=int, metavar=("WIDTH", "HEIGHT", "STRIDE"),
                    default=None, help="frame size and pose stride of the generated houses' "
                                       "scans (default: each bench's own, 320 240 2)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    render = [] if args.render is None else [
        flag for name, v in zip(("--width", "--height", "--stride"), args.render)
        for flag in (name, str(v))]
    plan = studies(args.seeds, args.tasks_per_house, render, args.quick)
    unknown = sorted(set(args.only or ()) - set(plan))
    if unknown:
        ap.error(f"unknown studies {', '.join(unknown)}; known: {', '.join(plan)}")
    (args.out / "commit.txt").write_text(commit() + "\n")
    failed = []
    for name, commands in plan.items():
        if args.only and name not in args.only:
            continue
        out = args.out / name
        out.mkdir(exist_ok=True)
        for cmd in commands:
            line = [sys.executable] + [c.replace("{out}", str(out)).replace("{root}", str(args.out))
                                       for c in cmd]
            t0 = time.perf_counter()
            with (out / "log.txt").open("a") as log:
                rc = subprocess.run(line, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
            print(f"{name}: {' '.join(cmd[1:])} -> rc {rc} in {time.perf_counter() - t0:.0f} s",
                  flush=True)
            if rc:
                failed.append(name)
        if name == "navigation":
            navigation_seeds(args.out, args.seeds)
    print(f"commit {commit()}; failed: {', '.join(failed) or 'none'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
