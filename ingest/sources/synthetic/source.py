"""The `synthetic` scene source: a procedural house, scanned along its trajectory and rendered
frame by frame on demand.

    open_source("synthetic:seed=3,rooms=6,floors=1,mode=blocking")
    open_source("synthetic:seed=3,rooms=4-7,obstacles=3,width=320,height=240,stride=4,noise=1")
    open_source("path/written/by/synthetic.save")       # a saved house (same options as kwargs)

Spec keys (also accepted as keyword options, which win): seed (default 0), rooms (N or LO-HI), floors, mode,
obstacles, lookalikes (house); width, height, hfov (degrees), stride (keep every n-th pose),
noise (0/1: depth noise and holes, seeded per frame) (rendering).

Frames carry ground-truth `labels` (category ids, `label_names`) and `instances` (instance ids
of `House.objects`, 0 for structure). `point_cloud()` raises FailedPrecondition: this source
is for testing perception from frames; the exact geometry is in `ground_truth()`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from herodb.errors import FailedPrecondition, InvalidArgument

from .. import register
from ..base import Frame, NavGraphData, PointCloud, SkippedFrame
from .categories import LABEL_NAMES
from .ground_truth import export_ground_truth, load
from .house import generate_house
from .model import House
from .render import DepthNoise, Renderer
from .trajectory import scan_trajectory

FORMAT = "synthetic"
PREFIX = "synthetic:"
FRAME_RATE = 10.0      # timestamps: the scan advances one pose per 0.1 s
_HOUSE_KEYS = {"seed", "rooms", "floors", "mode", "obstacles", "lookalikes"}
_RENDER_KEYS = {"width", "height", "hfov", "stride", "noise"}


def parse_spec(text: str) -> dict[str, Any]:
    """`synthetic:k=v,k=v` -> typed options."""
    body = text[len(PREFIX):] if text.startswith(PREFIX) else text
    out: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in body.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in _HOUSE_KEYS | _RENDER_KEYS:
            raise InvalidArgument(f"expected key=value with key one of "
                                  f"{', '.join(sorted(_HOUSE_KEYS | _RENDER_KEYS))}, got {item!r}",
                                  path=text, field=key or item)
        out[key] = value.strip()
    return out


def _typed(options: dict[str, Any], spec: str) -> dict[str, Any]:
    out = dict(options)
    try:
        for key in ("seed", "floors", "obstacles", "lookalikes", "width", "height", "stride"):
            if key in out and out[key] is not None:
                out[key] = int(out[key])
        if "hfov" in out:
            out["hfov"] = float(out["hfov"])
        if "noise" in out:
            out["noise"] = str(out["noise"]).lower() in ("1", "true", "yes")
        rooms = out.get("rooms")
        if isinstance(rooms, str):
            lo, _, hi = rooms.partition("-")
            out["rooms"] = (int(lo), int(hi)) if hi else int(lo)
    except ValueError as e:
        raise InvalidArgument(f"bad value: {e}", path=spec) from e
    return out


class SyntheticSource:
    format = FORMAT

    def __init__(self, house: House, *, path: str = "", width: int = 640, height: int = 480,
                 hfov: float = 90.0, stride: int = 1, noise: bool = False) -> None:
        if width < 8 or height < 8 or not 10 <= hfov <= 170 or stride < 1:
            raise InvalidArgument("need width, height >= 8, 10 <= hfov <= 170 and stride >= 1",
                                  path=path, field="width/height/hfov/stride")
        self.house, self.path = house, path
        self.width, self.height, self.hfov, self.noise = width, height, hfov, noise
        self.poses = scan_trajectory(house, stride=stride)
        self.skipped: list[SkippedFrame] = []
        self.label_names: dict[int, str] = dict(LABEL_NAMES)
        self.meta: dict[str, Any] = {
            "seed": house.seed, "params": dict(house.params), "width": width, "height": height,
            "hfov": hfov, "stride": stride, "noise": noise, "frames": len(self.poses),
            "floors": len(house.floors), "rooms": len(house.rooms),
            "movable_obstacles": len(house.movable_obstacles),
            "pose_convention": "camera-to-world, OpenCV camera axes, world z up, metres",
        }
        self._renderer: Renderer | None = None

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            self._renderer = Renderer(self.house, self.width, self.height, self.hfov,
                                      DepthNoise() if self.noise else None)
        return self._renderer

    def __len__(self) -> int:
        return len(self.poses)

    def frame(self, index: int) -> Frame:
        if not 0 <= index < len(self.poses):
            raise InvalidArgument(f"frame index {index} outside 0..{len(self.poses) - 1}", field="index")
        pose = self.poses[index]
        img = self.renderer.render(pose, noise_seed=(self.house.seed, index) if self.noise else None)
        return Frame(index=index, color=img.color, depth=img.depth, intrinsics=self.renderer.K.copy(),
                     pose=pose.copy(), timestamp=index / FRAME_RATE, name=f"frame-{index:06d}",
                     labels=img.labels, instances=img.instances)

    def frames(self) -> Iterator[Frame]:
        for i in range(len(self.poses)):
            yield self.frame(i)

    def ground_truth(self) -> House:
        return self.house

    def ground_truth_dict(self) -> dict[str, Any]:
        return export_ground_truth(self.house)

    def point_cloud(self) -> PointCloud:
        raise FailedPrecondition("the synthetic source yields rendered frames only; the exact "
                                 "geometry is in ground_truth()")

    def nav_graph(self) -> NavGraphData:
        raise FailedPrecondition("the synthetic source has no navigation graph of its own; "
                                 "free space is in ground_truth()")


def open_synthetic(path: str | Path, **options: Any) -> SyntheticSource:
    text = str(path)
    if text.startswith(PREFIX):
        opts = _typed({**parse_spec(text), **options}, text)
        house = generate_house(opts.pop("seed", 0),
                               **{k: opts.pop(k) for k in list(opts) if k in _HOUSE_KEYS})
    else:
        opts = _typed(dict(options), text)
        unknown = set(opts) & _HOUSE_KEYS
        if unknown:
            raise InvalidArgument(f"a saved house is fixed; cannot change {', '.join(sorted(unknown))}",
                                  path=text)
        house = load(path)
    unknown = set(opts) - _RENDER_KEYS
    if unknown:
        raise InvalidArgument(f"unknown option(s) {', '.join(sorted(unknown))}", path=text)
    return SyntheticSource(house, path=text, **opts)


def detect(path: Path) -> bool:
    return str(path).startswith(PREFIX) or (path.is_dir() and (path / "house.json").is_file())


register(FORMAT, detect, open_synthetic)
