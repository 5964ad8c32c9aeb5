"""Top-down PNG of navigation episodes: the ground-truth house, the built nav graph (interactive
nodes in red), and each method's walked trace from the start (black dot) toward the target
(gold box)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bench.agent import Outcome  # noqa: E402
from bench.tasks import Task  # noqa: E402
from ingest.sources.synthetic.topdown import draw_floor  # noqa: E402
from planner.render import draw_graph  # noqa: E402

COLOURS = {"baseline": "tab:purple", "herodb": "tab:green"}


def plot_episode(house, scene, task: Task, outcomes: dict[str, Outcome], out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 8))
    draw_floor(ax, house, task.floor)
    draw_graph(ax, scene.nav_graph())
    t = task.target
    ax.add_patch(plt.Rectangle(t.bbox_min[:2], t.bbox_max[0] - t.bbox_min[0],
                               t.bbox_max[1] - t.bbox_min[1], fill=False, ec="gold", lw=3))
    ax.plot(*task.start[:2], "ko", ms=8)
    for method, o in outcomes.items():
        xy = np.asarray(o.trace)[:, :2]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=COLOURS[method], lw=2,
                label=f"{method}: {'success' if o.success else 'fail'} PL {o.path_length:.1f} "
                      f"NE {o.nav_error:.1f} pushes {o.pushes} replans {o.replans} {o.note}")
    ax.set_title(f"house {house.seed} task {task.index}: {task.instruction}", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
