"""Batches on Dask (issue 18, part 3): a real ``distributed.LocalCluster``, and a real
``dask scheduler`` with ``dask worker`` processes on 127.0.0.1 (random free ports), stopped
afterwards. Nothing is mocked: a worker is killed with SIGKILL in the middle of a map."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from topomap.cli import main

pytest.importorskip("distributed")

DASK = str(Path(sys.executable).parent / "dask")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _outputs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def dask_maps(building_dir, tmp_path_factory) -> dict[str, Path]:
    """Two small buildings, a map with a truncated image, and a larger "victim" (synth_000
    at three times the resolution, nine times the cells) that is slow enough to be killed."""
    from topomap.grid import load_map, save_map

    d = tmp_path_factory.mktemp("daskmaps")
    for stem in ("synth_000", "synth_001"):
        for suffix in (".yaml", ".pgm"):
            shutil.copy(building_dir / f"{stem}{suffix}", d / f"{stem}{suffix}")
    (d / "broken.pgm").write_bytes(b"P5\n10 10\n255\n" + b"\x00" * 7)
    (d / "broken.yaml").write_text("image: broken.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
                                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = load_map(d / "synth_000.yaml")
    save_map(np.kron(g.state, np.ones((3, 3), dtype=np.uint8)), d / "victim.pgm", resolution=g.resolution / 3)
    return {"a": d / "synth_000.yaml", "b": d / "synth_001.yaml", "broken": d / "broken.yaml",
            "victim": d / "victim.yaml"}


@pytest.fixture(scope="module")
def serial_outputs(dask_maps, tiny_model_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    code = main(["build", str(dask_maps["a"]), str(dask_maps["b"]), "--model", str(tiny_model_path),
                 "-o", str(out), "--overlay", str(out), "--doors-as-edges", "-q"])
    assert code == 0
    return _outputs(out)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (one thread each, no nanny, so a
    killed worker stays dead). The scheduler gives each worker one task at a time and
    reports a task whose worker died at once (allowed-failures 0)."""
    distributed = pytest.importorskip("distributed")
    logs = tmp_path_factory.mktemp("dasklogs")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0",
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    procs = {}

    def start(args, name):
        log = open(logs / f"{name}.log", "wb")
        procs[name] = subprocess.Popen([DASK, *args], stdout=log, stderr=subprocess.STDOUT, env=env,
                                       stdin=subprocess.DEVNULL, start_new_session=True)

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], "scheduler")
        for i in range(2):
            start(["worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
                   "--no-dashboard", "--name", f"w{i}"], f"w{i}")
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=180)
        yield address, procs
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_local_cluster_gives_the_same_bytes(dask_maps, tiny_model_path, serial_outputs, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["build", str(dask_maps["a"]), str(dask_maps["b"]), "--model", str(tiny_model_path),
                 "-o", str(out), "--overlay", str(out), "--doors-as-edges", "--dask", "local:2"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert _outputs(out) == serial_outputs and len(serial_outputs) == 4
    assert "2 of 2 maps built" in err and "distributed" not in err  # no scheduler chatter


def test_scheduler_and_workers_same_bytes_and_a_bad_map(cluster, dask_maps, tiny_model_path, serial_outputs,
                                                       tmp_path):
    address, _ = cluster
    out = tmp_path / "out"
    # From another folder: workers get absolute paths; messages keep the paths as given.
    proc = subprocess.run([sys.executable, "-m", "topomap", "build", str(dask_maps["a"]), str(dask_maps["broken"]),
                           str(dask_maps["b"]), "--model", str(tiny_model_path), "-o", str(out),
                           "--overlay", str(out), "--doors-as-edges", "--dask", address,
                           "--summary", str(out / "summary.csv")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and "broken.pgm" in errors[0] and "truncated" in errors[0], proc.stderr
    assert "2 of 3 maps built" in proc.stderr
    got = _outputs(out)
    summary = got.pop("summary.csv").decode()
    assert got == serial_outputs
    assert [ln.split(",")[1] for ln in summary.splitlines()[1:]] == ["ok", "failed", "ok"]


def test_a_worker_killed_mid_map(cluster, dask_maps, tiny_model_path, tmp_path):
    import distributed

    address, procs = cluster
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "topomap", "build", str(dask_maps["victim"]), str(dask_maps["a"]),
           str(dask_maps["b"]), "--model", str(tiny_model_path), "-o", str(out), "--overlay", str(out),
           "--dask", address]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        with distributed.Client(address, timeout="60s") as client:
            deadline = time.monotonic() + 300
            while killed is None and time.monotonic() < deadline and proc.poll() is None:
                for worker, keys in client.processing().items():
                    if any("victim" in str(k) for k in keys):
                        name = client.scheduler_info()["workers"][worker]["name"]
                        procs[name].send_signal(signal.SIGKILL)
                        killed = worker
                        break
                time.sleep(0.05)
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "the victim map was never seen running"
    assert proc.returncode == 1, err
    errors = [ln for ln in err.splitlines() if "error" in ln]
    assert errors == [f"topomap: error: {dask_maps['victim']}: the worker died while building it"], err
    assert "2 of 3 maps built" in err
    # The other maps are done; the victim left nothing, not even a temporary file.
    assert sorted(p.name for p in out.iterdir()) == [
        "synth_000.graphml", "synth_000_overlay.png", "synth_001.graphml", "synth_001_overlay.png"]


def test_unreachable_scheduler(dask_maps, tiny_model_path, tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"  # nobody listens there
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    proc = subprocess.run([sys.executable, "-m", "topomap", "build", str(dask_maps["a"]), str(dask_maps["b"]),
                           "--model", str(tiny_model_path), "-o", str(tmp_path / "out"), "--dask", address],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"topomap: error: --dask {address}: cannot reach the Dask scheduler ("), proc.stderr
    assert "is `dask scheduler` running there?" in lines[0]
    assert not (tmp_path / "out").exists()
