"""ingest-many on a real Ray cluster started with `ray start` (a head node with two CPUs: two
worker processes), with one worker process killed while it builds a capture: every scene is
still committed. (One node keeps the test light on a loaded 2-core machine; Ray treats a worker
process on another node the same way.)"""
from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

import herodb

ray = pytest.importorskip("ray")
psutil = pytest.importorskip("psutil")

ROOT = Path(__file__).resolve().parents[2]
RAY = Path(sys.executable).with_name("ray")
HOUSES = [f"synthetic:seed={s},rooms=3,width=64,height=48,stride=30" for s in range(1, 5)]
TASK_TITLE = "ray::build_or_error"


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _node_ports() -> list[str]:
    names = ("--node-manager-port", "--object-manager-port", "--metrics-export-port",
             "--dashboard-agent-listen-port", "--dashboard-agent-grpc-port",
             "--runtime-env-agent-port")
    return [f"{n}={p}" for n, p in zip(names, _free_ports(len(names)))]


@pytest.fixture()
def cluster():
    """`ray start --head --num-cpus=2 --block` in its own process group (stopped by signalling
    only that group)."""
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")      # short: socket paths are limited
    port, client = _free_ports(2)
    # Ray's token authentication: a fresh token shared by this cluster's processes only; and
    # room for the node agents to start on a loaded machine
    env = {**os.environ, "PYTHONPATH": f"{ROOT}:{ROOT / 'clients' / 'python'}",
           "RAY_USAGE_STATS_ENABLED": "0", "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1",
           "RAY_AUTH_TOKEN": secrets.token_hex(32), "RAY_agent_register_timeout_ms": "600000"}
    common = ["--block", "--disable-usage-stats", f"--temp-dir={temp}"]
    procs = [subprocess.Popen([str(RAY), "start", "--head", f"--port={port}", "--num-cpus=2",
                               "--include-dashboard=false", f"--ray-client-server-port={client}",
                               "--node-ip-address=127.0.0.1", *common, *_node_ports()],
                              env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=(Path(temp) / "head.err").open("w"))]
    address = f"127.0.0.1:{port}"
    try:
        _wait_for(lambda: _gcs_up(address) or procs[0].poll() is not None, 300, "the Ray head")
        assert procs[0].poll() is None, (Path(temp) / "head.err").read_text()[-2000:]
        _wait_for(lambda: _cpus(address, env) >= 2, 420, "the head's two CPUs")
        yield address, env, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def _gcs_up(address: str) -> bool:
    host, port = address.split(":")
    with socket.socket() as s:
        return s.connect_ex((host, int(port))) == 0


def _cpus(address: str, env: dict) -> int:
    code = (f"import ray; ray.init(address={address!r}, log_to_driver=False); "
            "print(int(ray.cluster_resources().get('CPU', 0)))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=120)
    return int(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 and r.stdout.strip() else 0


def _wait_for(check, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(2)
    raise AssertionError(f"{what} did not come up in {timeout} s")


def _task_processes(procs) -> list:
    """Worker processes of our cluster (descendants of our `ray start`s) running a build."""
    out = []
    for p in procs:
        try:
            kids = psutil.Process(p.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            continue
        for k in kids:
            try:
                if TASK_TITLE in " ".join(k.cmdline()):
                    out.append(k)
            except psutil.Error:
                continue
    return out


@pytest.mark.timeout(1500)
def test_ingest_many_on_a_ray_cluster_survives_a_killed_worker(cluster, tmp_path):
    address, env, procs = cluster
    manifest = tmp_path / "fleet.json"
    manifest.write_text(json.dumps([{"path": h, "scene": f"house-{i}",
                                     "config": {"embed": {"embedder": "none"}}}
                                    for i, h in enumerate(HOUSES)]))
    db = tmp_path / "db"
    run = subprocess.Popen([sys.executable, "-m", "herodb.cli", "ingest-many", str(manifest),
                            "--db", str(db), "--ray", address, "--workers", "2",
                            "--format", "json"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.monotonic() + 900
    while killed is None and run.poll() is None and time.monotonic() < deadline:
        busy = _task_processes(procs)
        if busy:
            time.sleep(1.0)           # let it get into the pipeline
            try:
                busy[0].send_signal(signal.SIGKILL)
                killed = busy[0].pid
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.5)
    out, err = run.communicate(timeout=1200)
    assert killed is not None, f"no build task was ever seen running: {err}"
    assert run.returncode == 0, err
    rows = json.loads(out)
    assert sorted(r["scene"] for r in rows) == [f"house-{i}" for i in range(len(HOUSES))]
    assert all(r["status"] == "committed" for r in rows), rows
    with herodb.open(db) as handle:
        assert sorted(s.name for s in handle.scenes()) == sorted(r["scene"] for r in rows)
        for r in rows:
            assert len(handle.scene(r["scene"]).table("navnodes")) > 0
