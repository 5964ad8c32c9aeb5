"""The browser viewer in headless Chromium (DevTools protocol): the page loads and draws the
scene, a search highlights its hits, two clicks plan a path that moves the carton, and a new
version appears without a reload, embedded (a writer in the same process) and from a server
(a version another client commits through UpdateScene, followed through WatchScene). Skips
only when no chromium is installed."""
from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

import herodb
from browser import Browser, chromium
from factories import small_house
from herodb.model import PointSet

pytestmark = pytest.mark.skipif(chromium() is None, reason="chromium is not installed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def house_with_points():
    g = small_house()
    rng = np.random.default_rng(0)
    g.points = [PointSet(room, np.column_stack([rng.uniform(x0, x0 + 4, 3000),
                                                rng.uniform(0, 3, 3000), np.zeros(3000)]),
                         np.tile(colour, (3000, 1)))
                for room, x0, colour in ((10, 0, [200, 180, 150]), (11, 4, [150, 180, 200]))]
    return g


def count(img: np.ndarray, lo, hi) -> int:
    return int(np.all((img >= lo) & (img <= hi), axis=-1).sum())


def shows(page: Browser, lo, hi, pixels: int, timeout: float = 30.0) -> np.ndarray:
    """Wait until at least `pixels` pixels of the page fall in the colour range lo..hi."""
    end = time.monotonic() + timeout
    while True:
        img = page.screenshot()
        if count(img, lo, hi) >= pixels or time.monotonic() > end:
            return img
        time.sleep(0.5)


YELLOW = ([230, 210, 110], [255, 245, 170])     # search hits (255, 200, 0), lit
MAGENTA = ([180, 0, 180], [255, 80, 255])         # the path and moved obstacles (230, 0, 230)


def search_and_plan(page: Browser) -> None:
    """The scene is drawn; a search for "carton" highlights it; two clicks plan a path that
    moves it."""
    page.wait_for("document.body && document.body.innerText.includes('house v1')")
    page.wait_for("document.querySelector('canvas') !== null")
    bedroom = ([178, 197, 209], [202, 221, 233])     # its points (150, 180, 200), as drawn
    before = shows(page, *bedroom, 200)
    assert before.std() > 10 and count(before, *bedroom) >= 200     # the scene is drawn
    assert count(before, *YELLOW) < 50 and count(before, *MAGENTA) < 100

    box = page.evaluate("""(() => { const i = [...document.querySelectorAll('input')]
        .find(i => i.type === 'text' && i.getBoundingClientRect().width > 0);
        const r = i.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]
        })()""")
    page.click(*box)
    page.send("Input.insertText", text="carton")
    page.wait_for("document.activeElement.value === 'carton'")
    time.sleep(0.5)                                  # the value reaches the server
    page.evaluate("[...document.querySelectorAll('button')]"
                  ".find(b => b.innerText.trim() === 'Search').click()")
    text = page.wait_for("document.body.innerText.includes('hits for') && "
                         "document.body.innerText")
    assert "carton #23" in text
    assert count(shows(page, *YELLOW, 50), *YELLOW) >= 50

    w, h = page.evaluate("[innerWidth, innerHeight]")
    page.click(0.38 * w, h / 2)                      # in the kitchen
    page.wait_for("document.body.innerText.includes('click the goal')")
    page.click(0.62 * w, h / 2)                      # in the bedroom
    text = page.wait_for("document.body.innerText.includes('path ') && "
                         "document.body.innerText")
    assert "moves carton #23" in text
    assert count(shows(page, *MAGENTA, 100), *MAGENTA) >= 100


def test_view_search_plan_and_follow(tmp_path):
    from herodb.viewer import Viewer

    with herodb.connect(tmp_path / "db") as conn:
        conn.db.write_scene("house", house_with_points())
        viewer = Viewer(conn, "house", port=free_port())
        page = Browser(f"http://127.0.0.1:{viewer.port}/")
        try:
            search_and_plan(page)
            g = house_with_points()
            g.rooms[0].label = "pantry"
            conn.db.write_scene("house", g)             # a writer in this process
            text = page.wait_for("document.body.innerText.includes('house v2') && "
                                 "document.body.innerText", timeout=30)
            assert "moves carton" not in text and "hits for" not in text   # the old answers
            assert viewer.rooms[10]["label"] == "pantry"     # redrawn from v2 (labels are WebGL)
        finally:
            page.close()
            viewer.stop()


def serve(db, *extra: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", str(db),
                             "--port", "0", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.startswith("herodb serving on 127.0.0.1:"), proc.stderr.read()
    return proc, int(line.rsplit(":", 1)[1])


def view(*args: str) -> tuple[subprocess.Popen, str]:
    """`herodb view ARGS` in a fresh process, and the line it prints once it serves."""
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "view", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = ""
    for _ in range(40):                                   # viser's banner, then ours
        line = proc.stdout.readline()
        if line.startswith("viewing") or not line:
            break
    return proc, line


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_herodb_view_from_a_server_shows_versions_another_client_commits(tmp_path):
    """Three processes: the server, `herodb view --server`, and this test committing a new
    version through UpdateScene; the page shows it without a reload."""
    from herodb_client import Client

    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", house_with_points())
    tokens = tmp_path / "tokens.txt"
    tokens.write_text("r-0123456789abcdef read\nw-0123456789abcdef write\n")
    (tmp_path / "read.token").write_text("r-0123456789abcdef\n")
    server, port = serve(tmp_path / "db", "--token-file", str(tokens))
    viewer, line = None, ""
    try:
        vport = free_port()                          # the viewer holds a read token only
        viewer, line = view("--server", f"127.0.0.1:{port}", "--token-file",
                            str(tmp_path / "read.token"), "--port", str(vport))
        assert line == f"viewing house v1 at http://127.0.0.1:{vport}/ (Ctrl-C to stop)\n", \
            viewer.stderr.read() if not line else line
        page = Browser(f"http://127.0.0.1:{vport}/")
        try:
            search_and_plan(page)                   # through Search and PlanPath
            with Client(f"127.0.0.1:{port}", token="w-0123456789abcdef", timeout=30) as c:
                got = c.update_scene("house", [{"op": "set_label", "object_id": 23,
                                                "label": "crate"}])
            assert got.version == 2
            text = page.wait_for("document.body.innerText.includes('house v2') && "
                                 "document.body.innerText", timeout=60)
            assert "moves carton" not in text and "hits for" not in text
        finally:
            page.close()
    finally:
        if viewer is not None:
            stop(viewer)
        stop(server)


def test_herodb_view_serves_the_page_from_a_subprocess(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house())
    port = free_port()
    proc, line = view("--db", str(tmp_path / "db"), "--port", str(port))
    try:
        assert line == f"viewing house v1 at http://127.0.0.1:{port}/ (Ctrl-C to stop)\n"
        html = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30).read().decode()
        assert "<html" in html.lower() and "script" in html
        # the directory is open read-only: another reader may use it meanwhile
        r = subprocess.run([sys.executable, "-m", "herodb.cli", "scenes", "--db",
                            str(tmp_path / "db")], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "house" in r.stdout, r.stderr
    finally:
        stop(proc)
    r = subprocess.run([sys.executable, "-m", "herodb.cli", "view", "--db", str(tmp_path / "db"),
                        "--scene", "nope", "--port", str(port)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "no scene named 'nope'" in r.stderr
