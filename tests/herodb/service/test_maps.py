"""ROS-shaped answers and drawings over the wire: GetFloorMap (nav_msgs/OccupancyGrid layout),
PlanPath poses, RenderMap; the same from the embedded backend and from `herodb render`."""
from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

import herodb
from factories import small_house
from herodb.model import PointSet
from herodb.service.server import ServerConfig, start
from herodb_client import HeroDBClientError, ros
from service_env import TOKENS, client_for


@pytest.fixture(scope="module")
def mapped(tmp_path_factory, token_file):
    """A server over the small house whose map has unknown cells and whose bed has points, and
    the same database again for embedded use (the server holds its own)."""
    root = tmp_path_factory.mktemp("maps")
    g = small_house()
    g.floor_maps[0].occupancy[50:, :20] = 255
    g.points = [PointSet(22, np.array([[6.0, 1.0, 0.5], [7.0, 2.0, 0.5]]), np.full((2, 3), 200))]
    for name in ("served", "local"):
        with herodb.open(root / name) as db:
            db.write_scene("house", g)
            db.write_scene("house", small_house())          # version 2 has a fully known map
    s = start(ServerConfig(db=root / "served", port=0, token_file=token_file, workers=4))
    yield s, root / "local", g
    s.stop(grace=2.0)


def test_floor_map_is_an_occupancy_grid(mapped):
    server, path, g = mapped
    with client_for(server) as c:
        fm = c.get_floor_map("house", version=1)
        assert (fm.floor_id, fm.level, fm.frame_id) == (2, 0, "map")
        assert (fm.width, fm.height, fm.resolution) == (160, 60, 0.05)
        occ = g.floor_maps[0].occupancy
        expected = np.where(occ == 0, 0, np.where(occ == 1, 100, -1))
        assert fm.data.dtype == np.int8 and (fm.data == expected).all()
        assert (fm.data[50:, :20] == -1).all() and fm.data[0, 40] == 100 and fm.data[30, 40] == 0
        assert fm.origin.tolist() == [0, 0, 0, 0, 0, 0, 1]
        assert (fm.navigable == g.floor_maps[0].navigable).all()
        assert (c.get_floor_map("house").data >= 0).all()        # version 2: all known
        msg = ros.occupancy_grid(fm, stamp=12.5)
        assert msg["header"] == {"stamp": {"sec": 12, "nanosec": 500_000_000}, "frame_id": "map"}
        assert msg["info"]["width"] == 160 and msg["info"]["height"] == 60
        assert msg["info"]["origin"]["orientation"] == {"x": 0, "y": 0, "z": 0, "w": 1}
        # row-major from the origin: cell (row r, col c) is data[r * width + c]
        assert msg["data"][30 * 160 + 80] == 0 and msg["data"][10 * 160 + 80] == 100
        assert len(msg["data"]) == 160 * 60
        with pytest.raises(HeroDBClientError) as err:
            c.get_floor_map("house", floor_id=10)                   # a room, not a floor
        assert err.value.code.name == "NOT_FOUND"
    with herodb.connect(str(path), read_only=True) as local:
        mine = local.get_floor_map("house", version=1)
    assert (mine.data == fm.data).all() and mine.origin.tolist() == fm.origin.tolist()


def test_path_poses_face_the_next_waypoint(mapped):
    server, _, _ = mapped
    with client_for(server) as c:
        p = c.plan_path("house", (0.5, 1.5, 0), (7.5, 1.5, 0))
    assert p.frame_id == "map" and p.poses.shape == (len(p.waypoints), 7)
    assert np.allclose(p.poses[:, :3], p.waypoints)
    q = p.poses[:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1) and np.allclose(q[:, :2], 0)
    yaw = 2 * np.arctan2(q[:, 2], q[:, 3])
    step = np.diff(p.waypoints[:, :2], axis=0)
    assert np.allclose(np.cos(yaw[:-1]), step[:, 0] / np.linalg.norm(step, axis=1))
    assert np.allclose(np.sin(yaw[:-1]), step[:, 1] / np.linalg.norm(step, axis=1))
    assert yaw[-1] == pytest.approx(yaw[-2])
    # the first leg (0.5, 1.5) -> (1.5, 0.5) heads south-east
    assert np.degrees(yaw[0]) == pytest.approx(-45)
    msg = ros.path(p, stamp=1.0)
    assert msg["header"]["frame_id"] == "map" and len(msg["poses"]) == len(p.waypoints)
    assert msg["poses"][0]["pose"]["position"] == {"x": 0.5, "y": 1.5, "z": 0.0}


def _image(png: bytes) -> np.ndarray:
    return imread(io.BytesIO(png), format="png")


def test_render_map_remote_equals_embedded_and_draws_the_path(mapped, tmp_path):
    server, path, _ = mapped
    with client_for(server) as c:
        png, p = c.render_map("house", path=((0.5, 1.5, 0), (7.5, 1.5, 0)), highlight=[22],
                              version=1)
        assert p.reachable and [i.object_id for i in p.interactions] == [23]
        plain, none = c.render_map("house", version=1)
        assert none is None
        with pytest.raises(HeroDBClientError) as err:
            c.render_map("house", level=3)
        assert err.value.code.name == "NOT_FOUND"
    img = _image(png)
    magenta = (img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] > 0.9)
    sky = (img[..., 0] < 0.05) & (abs(img[..., 1] - 0.75) < 0.05) & (img[..., 2] > 0.95)
    assert magenta.sum() > 500 and sky.sum() > 300              # the path and the highlight
    assert (_image(plain)[..., :3] == [1, 0, 1]).all(axis=-1).sum() < magenta.sum() / 10
    out = tmp_path / "local.png"
    cmd = [sys.executable, "-m", "herodb.cli", "render", "house", "--version", "1",
           "--path", "0.5,1.5,0:7.5,1.5,0", "--highlight", "22", "--out"]
    r = subprocess.run([*cmd, str(out), "--db", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "carton #23" in r.stdout
    assert np.array_equal(_image(out.read_bytes()), img)
    token = tmp_path / "token"
    token.write_text(TOKENS["read"])
    remote = tmp_path / "remote.png"
    r = subprocess.run([*cmd, str(remote), "--server", f"127.0.0.1:{server.port}",
                        "--token-file", str(token)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert np.array_equal(_image(remote.read_bytes()), img)
    r = subprocess.run([*cmd[:-2], "--out", str(tmp_path / "bad.png"), "--path", "1,2:3",
                        "--db", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "X,Y,Z:X,Y,Z" in r.stderr and not (tmp_path / "bad.png").exists()


def test_ros_example_prints_the_messages(mapped, tmp_path):
    import json
    from pathlib import Path

    server, _, _ = mapped
    example = (Path(__file__).resolve().parents[3] / "clients" / "python" / "examples"
               / "ros_messages.py")
    r = subprocess.run([sys.executable, str(example), "--server", f"127.0.0.1:{server.port}",
                        "--token", TOKENS["read"], "--scene", "house", "--from", "0.5,1.5,0",
                        "--to", "7.5,1.5,0", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "160 x 60 cells of 0.05 m" in r.stdout and "0 unknown" in r.stdout
    path = json.loads((tmp_path / "path.json").read_text())
    assert path["header"]["frame_id"] == "map" and len(path["poses"]) >= 2
    grid = json.loads((tmp_path / "occupancy_grid.json").read_text())
    assert len(grid["data"]) == 160 * 60 and set(grid["data"]) == {0, 100}
