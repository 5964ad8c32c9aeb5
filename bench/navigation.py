"""Interactive navigation benchmark (the paper's Table 4) on procedural houses.

    python bench/navigation.py --houses 8 --tasks-per-house 20 --seed 0 --out runs/nav

For each house (categories in the paper's order: 3 non-blocking, 3 blocking, 2 mixed): render
its scan, ingest the frames into HeroDB (geometry, rooms, objects and nav graph built from the
frames; object labels in the oracle-label setting: the renderer's per-pixel category channel,
majority-voted onto the built objects), draw "Find the X in the Y" tasks from several start
points, and let the simulated agent of `bench/agent.py` execute both methods in the
ground-truth world:
- baseline: the same built graph, planned without interactions (static);
- herodb:  interaction-aware planning (obstacles judged movable may be pushed), with the
  ingest's defaults: the paper's traversability update (EF by K-shell iteration factor, then
  SF on what EF keeps, verifier `navigation.verifier`).
Success: within 1.5 m of the target's centre (`planner.metrics`); `success_footprint` is the
variant within 1.5 m of its footprint. With `--lifelong` the tasks of a house run in sequence on
one database (each push outcome reported to it, `Scene.report_interaction`); otherwise every
task starts from the scene as ingested.
Writes DIR/results.csv (one row per task and method), DIR/summary.md (per house, per category
beside the paper's numbers, per task kind), DIR/navigation.png and DIR/run.json (the settings and
per-house facts). Runs split by --house-ids merge into one set of these files:

    python bench/navigation.py --merge runs/nav-a runs/nav-b --out runs/nav
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

import herodb  # noqa: E402
from bench.agent import Outcome, live_updates, run_episode  # noqa: E402
from bench.episode_plot import plot_episode  # noqa: E402
from bench.tasks import Task, make_tasks  # noqa: E402
from ingest.sources.synthetic import generate_house  # noqa: E402
from ingest.sources.synthetic.source import SyntheticSource  # noqa: E402
from planner.metrics import Episode, compare  # noqa: E402

CATEGORIES = ("non-blocking",) * 3 + ("blocking",) * 3 + ("mixed",) * 2
METHODS = ("baseline", "herodb")
FIELDS = ("house", "category", "task", "method", "success", "path_length", "nav_error", "spl",
          "task_kind", "failed_pushes", "success_footprint", "lookalike", "instruction",
          "oracle_length", "static_length", "grounded_label", "pushes", "replans", "version",
          "note")
KINDS = ("blocked", "shortcut", "open")
# The paper's Table 4 (HM3D): per scene ID (PL, NE, SPL, SR) baseline then HERO.
PAPER = {1: ("non-blocking", (19.0, 1.2, 40.6, 80.0), (13.1, 1.4, 72.1, 100.0)),
         2: ("non-blocking", (20.6, 5.3, 28.8, 40.0), (14.6, 0.4, 73.9, 100.0)),
         3: ("non-blocking", (39.0, 3.1, 45.1, 80.0), (23.4, 1.2, 75.2, 100.0)),
         4: ("blocking", (9.2, 9.2, 3.3, 5.0), (9.2, 3.5, 64.5, 85.0)),
         5: ("blocking", (5.4, 7.9, 5.2, 10.0), (5.4, 0.8, 74.0, 95.0)),
         6: ("blocking", (11.0, 6.7, 13.4, 20.0), (10.7, 1.1, 65.3, 93.3)),
         7: ("mixed", (17.4, 6.7, 43.3, 65.0), (17.6, 0.6, 68.9, 95.0)),
         8: ("mixed", (13.2, 1.7, 49.6, 75.0), (11.2, 1.0, 71.1, 95.0))}


@dataclass
class RenderOptions:
    width: int = 320
    height: int = 240
    stride: int = 2


def house_for(index: int, seed: int, rooms: tuple[int, int] = (5, 7)):
    """(category, house): every house holds one fixed look-alike, at the doorway with the
    longest detour that the plan can do without (a chokepoint)."""
    category = CATEGORIES[index % len(CATEGORIES)]
    return category, generate_house(seed * 1000 + index, rooms=rooms, mode=category, lookalikes=1)


def ingest_house(db: herodb.Database, name: str, house, render: RenderOptions) -> float:
    source = SyntheticSource(house, width=render.width, height=render.height,
                             stride=render.stride)
    t0 = time.perf_counter()
    db.ingest(source, scene=name)
    return time.perf_counter() - t0


def run_house(db: herodb.Database, index: int, seed: int, tasks_per_house: int,
              render: RenderOptions, reuse: bool = False, lifelong: bool = False,
              plots: Path | None = None) -> tuple[list[dict], dict]:
    """Ingest one house, run every task with both methods; with `plots`, render each episode
    where the methods' outcomes differ or HeroDB fails."""
    category, house = house_for(index, seed)
    name = f"house{index + 1}-seed{house.seed}"
    ingest_s = math.nan
    if not (reuse and name in {s.name for s in db.scenes()}):
        ingest_s = ingest_house(db, name, house, render)
    ingested = db.scene(name)
    if lifelong and not live_updates(ingested):
        raise SystemExit("--lifelong needs Scene.report_interaction (live scene updates), which "
                         "this build of HeroDB does not have")
    tasks = make_tasks(house, tasks_per_house, seed)
    rows, scene, as_ingested = [], ingested, None
    for task in tasks:
        start = scene.version
        outcomes = {"baseline": run_episode(ingested, house, task, interactive=False),
                    "herodb": run_episode(scene, house, task, interactive=True)}
        scene = outcomes["herodb"].scene
        if not lifelong and scene.version != start:
            # the next task starts from the scene as ingested: commit that content again
            as_ingested = as_ingested or ingested.graph()
            scene = db.scene(name, version=db.write_scene(name, as_ingested))
        rows += [_row(index + 1, category, task, m, o) for m, o in outcomes.items()]
        if plots is not None and (not outcomes["herodb"].success or
                                  outcomes["herodb"].success != outcomes["baseline"].success):
            plot_episode(house, ingested, task, outcomes,
                         plots / f"house{index + 1}-task{task.index}.png")
    info = {"house": index + 1, "category": category, "seed": house.seed,
            "movable": len(house.movable_obstacles),
            "lookalikes": len(house.obstacles) - len(house.movable_obstacles),
            "tasks": len(tasks), "ingest_s": ingest_s,
            "interactive_nodes": ingested.table("navnodes")["kind"].to_pylist().count("interactive"),
            "verifier": ingested.stats.get("verifier"), "live_updates": live_updates(ingested),
            "efficiency": ingested.params.get("navigation", {}).get("efficiency")}
    return rows, info


def _row(house: int, category: str, task: Task, method: str, out: Outcome) -> dict:
    return {"house": house, "category": category, "task": task.index, "method": method,
            "success": int(out.success), "path_length": round(out.path_length, 3),
            "nav_error": round(out.nav_error, 3), "spl": round(out.spl, 4),
            "task_kind": task.kind, "failed_pushes": out.failed_pushes,
            "success_footprint": int(out.success_footprint), "lookalike": int(task.lookalike),
            "instruction": task.instruction, "oracle_length": round(task.oracle_length, 3),
            "static_length": round(task.static_length, 3),
            "grounded_label": out.grounded_label or "", "pushes": out.pushes,
            "replans": out.replans, "version": getattr(out.scene, "version", ""),
            "note": out.note}


def summarise(rows: list[dict], key: str) -> dict:
    """{group: {method: Summary}} with PL over the tasks both methods solved."""
    out = {}
    for group in sorted({r[key] for r in rows}, key=str):
        eps = {m: [Episode(f"{r['house']}:{r['task']}", bool(r["success"]),
                           float(r["path_length"]), float(r["oracle_length"]),
                           float(r["nav_error"]))
                   for r in rows if r[key] == group and r["method"] == m] for m in METHODS}
        s = compare(eps["baseline"], eps["herodb"])
        out[group] = {"baseline": s["baseline"], "herodb": s["method"]}
    return out


def _fmt(s) -> str:
    pl = "-" if math.isnan(s.pl) else f"{s.pl:.1f}"
    return f"{pl} | {s.ne:.1f} | {100 * s.spl:.1f} | {100 * s.sr:.1f}"


def _rate(rows: list[dict], column: str) -> str:
    return f"{100 * np.mean([int(r[column]) for r in rows]):.1f}" if rows else "-"


def _mean(rows: list[dict], column: str) -> str:
    return f"{np.mean([float(r[column]) for r in rows]):.2f}" if rows else "-"


def write_summary(rows: list[dict], infos: list[dict], out: Path, args) -> str:
    by_house, by_cat = summarise(rows, "house"), summarise(rows, "category")
    hero = [r for r in rows if r["method"] == "herodb"]
    verifiers = sorted({str(i["verifier"]) for i in infos})
    efficiency = sorted({str(i["efficiency"]) for i in infos})
    lines = [
        "# Interactive navigation (paper Table 4 layout)", "",
        f"Houses: {len(infos)} procedural houses (seed {args.seed}), up to "
        f"{args.tasks_per_house} tasks per house drawn in seeded order (\"Find the X in the Y\" "
        f"from several start points, not selected by kind), frames rendered at "
        f"{args.width}x{args.height}, every {args.stride}th pose of the scan. Object labels: "
        "oracle-label setting (renderer's category channel, majority vote onto built objects); "
        "geometry, rooms, objects and the nav graph are built from the frames. "
        "Baseline = the same graph without interactions.", "",
        f"- **Traversability update**: efficiency filter `{', '.join(efficiency)}`, then "
        f"semantic filter by the `{', '.join(verifiers)}` verifier on what it keeps.",
        "- **Success rule**: the agent stops within 1.5 m (2-D Euclidean) of the target's "
        "centre (`planner.metrics`, the paper's rule); NE (m) is that distance. "
        "SR (footprint) = within 1.5 m of the target's footprint.",
        f"- **Episodes**: {'lifelong: the tasks of a house run in sequence on one database' if args.lifelong else 'every task starts from the scene as ingested'}; "
        + ("each push outcome is reported to the database (Scene.report_interaction) and the "
           "agent replans on the new version." if all(i["live_updates"] for i in infos) else
           "this build has no Scene.report_interaction, so push outcomes are not recorded: "
           "after a failed push the agent replans with the nav nodes at the blockage avoided, "
           "within the episode only."),
        "- PL (m) over tasks both methods solved; SPL and SR in %.", "",
        "| ID | Category | # Movable | # Look-alikes | # Tasks | Baseline PL | NE | SPL | SR | "
        "HeroDB PL | NE | SPL | SR | SR (footprint) base / HeroDB | Paper baseline PL/NE/SPL/SR "
        "| Paper HERO PL/NE/SPL/SR |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for info in infos:
        s = by_house[info["house"]]
        paper = PAPER.get(info["house"])
        ptxt = (" / ".join(f"{v:g}" for v in paper[1]), " / ".join(f"{v:g}" for v in paper[2])
                ) if paper and paper[0] == info["category"] else ("", "")
        here = [r for r in rows if r["house"] == info["house"]]
        lines.append(f"| {info['house']} | {info['category']} | {info['movable']} | "
                     f"{info['lookalikes']} | {info['tasks']} | {_fmt(s['baseline'])} | "
                     f"{_fmt(s['herodb'])} | {_footprint(here)} | {ptxt[0]} | {ptxt[1]} |")
    lines += ["", "By house category:", "",
              "| Category | # Tasks | Baseline PL | NE | SPL | SR | HeroDB PL | NE | SPL | SR | "
              "SR (footprint) base / HeroDB |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for cat, s in by_cat.items():
        here = [r for r in rows if r["category"] == cat]
        lines.append(f"| {cat} | {len(here) // 2} | {_fmt(s['baseline'])} | "
                     f"{_fmt(s['herodb'])} | {_footprint(here)} |")
    by_kind = summarise(rows, "task_kind")
    lines += ["", "By task kind (blocked: no path with the obstacles in place; shortcut: moving "
              "them saves > 1 m; open: otherwise):", "",
              "| Task kind | # Tasks | Baseline PL | NE | SPL | SR | HeroDB PL | NE | SPL | SR | "
              "SR (footprint) base / HeroDB | HeroDB failed pushes / task |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for kind in [k for k in KINDS if k in by_kind]:
        here = [r for r in rows if r["task_kind"] == kind]
        lines.append(f"| {kind} | {len(here) // 2} | {_fmt(by_kind[kind]['baseline'])} | "
                     f"{_fmt(by_kind[kind]['herodb'])} | {_footprint(here)} | "
                     f"{_mean([r for r in here if r['method'] == 'herodb'], 'failed_pushes')} |")
    lines += ["", "PL against what the houses allow, over the tasks both methods solved: the "
              "ground-truth geodesic with every obstacle moved against the one with them in "
              "place (an oracle's PL change):", "",
              "| Category | # Both solved | Baseline PL | HeroDB PL | HeroDB change | "
              "Ground truth in place | moved | Oracle bound |", "|---|---|---|---|---|---|---|---|"]
    lines += [pl_bound(rows, cat) for cat in by_cat]
    look = [r for r in hero if int(r["lookalike"])]
    lines += ["", f"Look-alike tasks (moving the fixed look-alikes too would save > 1 m): "
              f"{len(look)}; HeroDB failed pushes per look-alike task {_mean(look, 'failed_pushes')}, "
              f"per task overall {_mean(hero, 'failed_pushes')}; HeroDB SR on them "
              f"{_rate(look, 'success')} %."]
    if args.lifelong:
        lines += ["", "Lifelong: HeroDB failed pushes by task index (summed over houses):", "",
                  "| Task index | " + " | ".join(str(i) for i in range(args.tasks_per_house)) + " |",
                  "|---|" + "---|" * args.tasks_per_house,
                  "| failed pushes | " + " | ".join(
                      str(sum(int(r["failed_pushes"]) for r in hero if int(r["task"]) == i))
                      for i in range(args.tasks_per_house)) + " |"]
    lines += ["", "Ingest time per house (s): " + ", ".join(
        f"{i['house']}: {i['ingest_s']:.1f}" for i in infos)]
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    return text


def pl_bound(rows: list[dict], category: str) -> str:
    """One table row: mean PL of both methods over the category's tasks both solved, and the
    ground-truth geodesics with the obstacles in place and all moved on the same tasks."""
    by_task: dict[tuple, dict] = {}
    for r in rows:
        if r["category"] == category:
            by_task.setdefault((r["house"], r["task"]), {})[r["method"]] = r
    both = [t for t in by_task.values() if len(t) == 2 and all(int(r["success"]) for r in t.values())
            and math.isfinite(float(t["herodb"]["static_length"]))]
    if not both:
        return f"| {category} | 0 | - | - | - | - | - | - |"
    base, hero, static, moved = (float(np.mean([float(t[m][c]) for t in both])) for m, c in (
        ("baseline", "path_length"), ("herodb", "path_length"), ("herodb", "static_length"),
        ("herodb", "oracle_length")))
    return (f"| {category} | {len(both)} | {base:.2f} | {hero:.2f} | {100 * (hero / base - 1):+.1f} % | "
            f"{static:.2f} | {moved:.2f} | {100 * (moved / static - 1):+.1f} % |")


def _footprint(rows: list[dict]) -> str:
    return " / ".join(_rate([r for r in rows if r["method"] == m], "success_footprint")
                      for m in METHODS)


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_cat = summarise(rows, "category")
    cats = list(by_cat)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, (metric, label) in zip(axes, (("sr", "SR (%)"), ("spl", "SPL (%)"), ("pl", "PL (m)"))):
        for j, m in enumerate(METHODS):
            vals = [getattr(by_cat[c][m], metric) * (100 if metric != "pl" else 1) for c in cats]
            ax.bar(np.arange(len(cats)) + (j - 0.5) * 0.38, np.nan_to_num(vals), width=0.38,
                   label=m)
        ax.set_xticks(range(len(cats)), cats)
        ax.set_title(label)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / "navigation.png", dpi=110)
    plt.close(fig)


INT_FIELDS = ("house", "task", "success", "failed_pushes", "success_footprint", "lookalike",
              "pushes", "replans")


def read_results(path: Path) -> list[dict]:
    """The rows of a results.csv, integer columns as ints (as `run_house` made them)."""
    with path.open(newline="") as f:
        return [{**r, **{k: int(r[k]) for k in INT_FIELDS}} for r in csv.DictReader(f)]


# what a summary depends on besides the rows: runs merge only where these agree
RUN_SETTINGS = ("seed", "tasks_per_house", "width", "height", "stride", "lifelong")


def write_results(rows: list[dict], infos: list[dict], args) -> str:
    with (args.out / "results.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    houses = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in i.items()}
              for i in infos]
    (args.out / "run.json").write_text(json.dumps(
        {"settings": {k: getattr(args, k) for k in RUN_SETTINGS}, "houses": houses}, indent=1))
    plot(rows, args.out)
    return write_summary(rows, infos, args.out, args)


def merge_runs(dirs: list[Path], out: Path) -> str:
    """Merge runs of one seed split by --house-ids (each DIR with results.csv and run.json, in
    the order given) into OUT's results.csv, summary.md, navigation.png and run.json."""
    rows: list[dict] = []
    infos: list[dict] = []
    settings: dict | None = None
    for d in dirs:
        try:
            run = json.loads((d / "run.json").read_text())
            here = read_results(d / "results.csv")
        except FileNotFoundError as exc:
            raise SystemExit(f"--merge: {exc.filename} is missing (not a bench/navigation.py "
                             "output folder, or one written before run.json existed)") from None
        if settings is None:
            settings = run["settings"]
        for key in RUN_SETTINGS:
            if run["settings"].get(key) != settings.get(key):
                raise SystemExit(f"--merge: {d / 'run.json'} has {key} = "
                                 f"{run['settings'].get(key)!r}, {dirs[0] / 'run.json'} has "
                                 f"{settings.get(key)!r}; only runs with the same settings merge")
        seen = {i["house"] for i in infos}
        for info in run["houses"]:
            if info["house"] in seen:
                raise SystemExit(f"--merge: house {info['house']} is in {d} and in an earlier "
                                 "folder; each house may come from one run only")
            infos.append({**info, "ingest_s": math.nan if info["ingest_s"] is None
                          else info["ingest_s"]})
        rows += here
    out.mkdir(parents=True, exist_ok=True)
    return write_results(rows, infos, argparse.Namespace(out=out, **(settings or {})))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--houses", type=int, default=8)
    ap.add_argument("--tasks-per-house", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--merge", type=Path, nargs="+", default=None, metavar="DIR",
                    help="run nothing: merge these output folders (one seed, split by "
                         "--house-ids) into OUT")
    ap.add_argument("--width", type=int, default=RenderOptions.width)
    ap.add_argument("--height", type=int, default=RenderOptions.height)
    ap.add_argument("--stride", type=int, default=RenderOptions.stride)
    ap.add_argument("--house-ids", type=int, nargs="+", default=None,
                    help="run these house IDs (1-based, in this order) instead of 1..HOUSES")
    ap.add_argument("--plots", action="store_true",
                    help="render episodes where HeroDB fails or the methods differ to OUT/episodes")
    ap.add_argument("--lifelong", action="store_true",
                    help="run each house's tasks in sequence on one database, push outcomes "
                         "reported to it (needs Scene.report_interaction)")
    ap.add_argument("--reuse", action="store_true",
                    help="keep houses already ingested into the database by an earlier run")
    ap.add_argument("--db", type=Path, default=None,
                    help="database folder (default OUT/db); with --reuse, another run's houses")
    args = ap.parse_args(argv)
    if args.merge:
        print(merge_runs(args.merge, args.out))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    render = RenderOptions(args.width, args.height, args.stride)
    rows, infos = [], []
    plots = args.out / "episodes" if args.plots else None
    if plots:
        plots.mkdir(exist_ok=True)
    order = args.house_ids or list(range(1, args.houses + 1))
    with herodb.open(args.db or args.out / "db") as db:
        for house_id in order:
            house_rows, info = run_house(db, house_id - 1, args.seed, args.tasks_per_house,
                                         render, reuse=args.reuse, lifelong=args.lifelong,
                                         plots=plots)
            rows += house_rows
            infos.append(info)
            print(f"house {house_id} ({info['category']}): {info['tasks']} tasks, ingest "
                  f"{info['ingest_s']:.1f} s", flush=True)
            write_results(rows, infos, args)      # after every house: a cut-short run keeps them
    print(write_results(rows, infos, args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
