"""Regenerate every table and figure of docs/evaluation.md at the current commit.

    python bench/run_all.py --out runs/all [--seeds 0 1 2] [--only navigation scannet ...]

Runs the studies one after another (each is heavy; the machine may be shared), each into
OUT/<study>/, and writes OUT/commit.txt with the commit and whether the tree was clean, so
every table can say where it came from. A study that fails is reported and the others still run;
the exit status is non-zero if any failed.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]


def studies(seeds: list[int], tasks: int, render: list[str]) -> dict[str, list[list[str]]]:
    """study name -> the bench command lines (after `python`), `{out}` standing for its folder
    and `{root}` for the run's."""
    nav = [["bench/navigation.py", "--houses", "8", "--tasks-per-house", str(tasks), "--seed",
            str(s), "--out", f"{{out}}/seed{s}", *render] for s in seeds]
    return {
        "navigation": nav,
        "recognition": [["bench/recognition.py", "--houses", "4", "--seed", str(seeds[0]),
                         "--out", "{out}", *render]],
        "scannet": [["bench/scannet_instances.py", "--out", "{out}"]],
        # the first seed's houses again, each house's tasks in sequence on one database
        "lifelong": [["bench/navigation.py", "--houses", "8", "--tasks-per-house", str(tasks),
                      "--seed", str(seeds[0]), "--lifelong", "--reuse", "--db",
                      f"{{root}}/navigation/seed{seeds[0]}/db", "--out", "{out}", *render]],
        "nr3d": [["bench/grounding_nr3d.py", "--out", "{out}"]],
        "rooms": [["bench/room_retrieval.py", "--houses", "6", "--seed", str(seeds[0]),
                   "--out", "{out}"]],
    }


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
    ap.add_argument("--render", nargs=3, type=int, metavar=("WIDTH", "HEIGHT", "STRIDE"),
                    default=None, help="frame size and pose stride of the generated houses' "
                                       "scans (default: each bench's own, 320 240 2)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    render = [] if args.render is None else [
        flag for name, v in zip(("--width", "--height", "--stride"), args.render)
        for flag in (name, str(v))]
    plan = studies(args.seeds, args.tasks_per_house, render)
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
    print(f"commit {commit()}; failed: {', '.join(failed) or 'none'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
