"""The `synthetic` source through `open_source`, and the `herodb house` command."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from herodb.cli import main
from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.sources import open_source
from ingest.sources.synthetic import generate_house, save

SPEC = "synthetic:seed=3,rooms=4-6,floors=1,mode=blocking,width=64,height=48,stride=50"


def test_open_spec_yields_labelled_frames_lazily():
    src = open_source(SPEC)
    assert src.format == "synthetic" and len(src) > 5
    assert src.meta["seed"] == 3 and src.meta["params"]["mode"] == "blocking"
    assert 4 <= src.meta["rooms"] <= 6
    it = src.frames()
    f = next(it)
    assert f.index == 0 and f.color.shape == (48, 64, 3) and f.color.dtype == np.uint8
    assert f.depth.shape == (48, 64) and f.depth.dtype == np.float32
    assert f.labels.dtype == np.int32 and f.instances.shape == (48, 64)
    assert f.intrinsics[0, 0] == pytest.approx(32.0)     # 90 degree HFOV
    assert np.allclose(f.pose, src.poses[0])
    assert src.ground_truth().seed == 3
    assert set(np.unique(f.labels)) <= set(src.label_names)
    ids = {o.instance_id for o in src.ground_truth().objects} | {0}
    assert set(np.unique(f.instances)) <= ids
    with pytest.raises(FailedPrecondition):
        src.point_cloud()


def test_same_spec_same_bytes_and_options_override():
    a = open_source(SPEC + ",noise=1").frame(3)
    b = open_source(SPEC, noise=True).frame(3)
    assert a.color.tobytes() == b.color.tobytes() and a.depth.tobytes() == b.depth.tobytes()
    c = open_source(SPEC, width=32, height=24)
    assert c.frame(0).color.shape == (24, 32, 3)


def test_saved_house_is_detected(tmp_path):
    house = generate_house(4, rooms=3)
    save(house, tmp_path / "house")
    src = open_source(tmp_path / "house", width=32, height=24, stride=100)
    assert src.format == "synthetic"
    assert src.ground_truth().to_dict() == house.to_dict()
    with pytest.raises(InvalidArgument):
        open_source(tmp_path / "house", seed=2)


@pytest.mark.parametrize("spec", ["synthetic:seed=1,colour=red", "synthetic:seed=x", "synthetic:rooms=12",
                                  "synthetic:seed=1,width=2"])
def test_bad_specs_are_refused(spec):
    with pytest.raises(InvalidArgument):
        open_source(spec)


def test_house_command_writes_png_and_summary(tmp_path, capsys):
    out = tmp_path / "h.png"
    assert main(["house", "--seed", "2", "--rooms", "5", "--mode", "mixed", "--out", str(out),
                 "--save", str(tmp_path / "saved"), "--format", "json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["rooms"] == 5 and info["all_rooms_reachable_when_moved"]
    assert not info["all_rooms_reachable_as_is"]
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "saved" / "ground_truth.json").is_file()


def test_same_seed_same_bytes_in_another_process():
    """Nothing depends on process state (hash seeds, thread timing): a fresh interpreter builds
    the same house and renders the same frame."""
    import hashlib
    import subprocess
    import sys

    code = ("import hashlib, json; from ingest.sources import open_source; "
            f"s = open_source({SPEC!r}, noise=True); f = s.frame(2); "
            "h = hashlib.sha256(json.dumps(s.ground_truth().to_dict(), sort_keys=True).encode()); "
            "[h.update(a.tobytes()) for a in (f.color, f.depth, f.labels, f.instances)]; print(h.hexdigest())")
    root = Path(__file__).resolve().parents[4]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root,
                         env={"PYTHONHASHSEED": "12345", "HF_HUB_OFFLINE": "1", "PATH": ""}).stdout.strip()
    s = open_source(SPEC, noise=True)
    f = s.frame(2)
    h = hashlib.sha256(json.dumps(s.ground_truth().to_dict(), sort_keys=True).encode())
    for a in (f.color, f.depth, f.labels, f.instances):
        h.update(a.tobytes())
    assert out == h.hexdigest()
