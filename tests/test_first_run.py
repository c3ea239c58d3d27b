"""The first run on a cold numba cache says once, on stderr, that kernels are compiling.

Real subprocesses of ``python -m topomap`` (the console entry point) on a fresh
``NUMBA_CACHE_DIR``; the ``scan`` command (the ray-casting kernels only) keeps the cold compile
short. No timing here: benchmarks/first_run.py measures the first run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from topomap import _notice

NOTICE = "topomap: compiling kernels for first use"


def _tiny_map(folder):
    """A 2 m x 1.5 m room (0.1 m cells) with a 1-cell wall, as a P5 PGM and its YAML."""
    h, w = 15, 20
    rows = []
    for r in range(h):
        rows.append(bytes(0 if r in (0, h - 1) or c in (0, w - 1) else 254 for c in range(w)))
    (folder / "room.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + b"".join(rows))
    (folder / "room.yaml").write_text("image: room.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"
                                      "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return folder / "room.yaml"


def _scan(map_path, cache, cwd):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env["NUMBA_CACHE_DIR"] = str(cache)
    return subprocess.run([sys.executable, "-m", "topomap", "scan", str(map_path), "--at", "1.0,0.7", "--json"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_cold_cache_says_compiling_once_and_warm_says_nothing(tmp_path):
    map_path = _tiny_map(tmp_path)
    cache = tmp_path / "numba-cache"
    cold = _scan(map_path, cache, tmp_path)
    assert cold.returncode == 0, cold.stderr
    notices = [ln for ln in cold.stderr.splitlines() if ln.startswith(NOTICE)]
    assert len(notices) == 1, cold.stderr
    assert any(cache.rglob("*.nbi")), "the cold run wrote no numba cache"
    warm = _scan(map_path, cache, tmp_path)
    assert warm.returncode == 0, warm.stderr
    assert NOTICE not in warm.stderr, warm.stderr
    # The same scan either way: correctness does not depend on the cache.
    a, b = json.loads(cold.stdout), json.loads(warm.stdout)
    assert a == b and a["n_beams"] == len(a["ranges"]) and min(a["ranges"]) > 0


def test_notice_is_silent_unless_asked(capsys):
    """Library use (no stream set) prints nothing; with a stream, the line comes once."""
    import io

    saved = (_notice.stream, _notice._said)
    try:
        _notice.stream, _notice._said = None, False
        _notice.compiling()
        buf = io.StringIO()
        _notice.stream = buf
        _notice.compiling()
        _notice.compiling()
        assert buf.getvalue().count("\n") == 1 and buf.getvalue().startswith(NOTICE)
    finally:
        _notice.stream, _notice._said = saved
    assert capsys.readouterr().err == ""


def test_helper_signatures_name_real_kernels_with_their_arity():
    """Every kernel the helper compiles exists, and each signature parses to numba types with
    one type per argument (a stale entry would only waste the helper's time, never break a
    build, so nothing else would notice)."""
    import importlib
    import inspect

    from numba.core import types

    from topomap import _warm

    assert list(_warm.GROUPS) == ["relax", "graph"]
    for kernels in _warm.GROUPS.values():
        for module, name, sig in kernels:
            kernel = getattr(importlib.import_module(f"topomap.{module}"), name)
            argtypes = _warm.parse_signature(sig)
            assert all(isinstance(t, types.Type) for t in argtypes), (name, sig)
            assert len(argtypes) == len(inspect.signature(getattr(kernel, "py_func", kernel)).parameters), (name, sig)


def test_helper_signatures_are_the_ones_a_build_calls():
    """Every signature the helper compiles is the one a build of the demo map calls that kernel
    with, so that the build loads the helper's code from the cache instead of compiling the
    kernel again (a stale signature would only slow the first run: nothing else notices)."""
    import importlib
    from pathlib import Path

    import pytest

    from topomap import _warm, api

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("numba is off: no compiled signatures")
    api.build(Path(__file__).resolve().parent.parent / "maps" / "synth_000.yaml")
    for kernels in _warm.GROUPS.values():
        for module, name, sig in kernels:
            kernel = getattr(importlib.import_module(f"topomap.{module}"), name)
            called = [tuple(s) for s in kernel.signatures]
            assert _warm.parse_signature(sig) in called, (name, sig, called)


_LATE_COMPILES = """
import sys
from numba.core import event
from topomap import _notice, _warm
from topomap.cli import main

_notice.stream = sys.stderr  # as the console command: a cold cache starts the helper
state = {"after": False, "depth": 0, "waiting": False}
late = set()


class Listener(event.Listener):
    def on_start(self, ev):
        state["depth"] += 1

    def on_end(self, ev):
        state["depth"] -= 1
        d = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
        # a kernel the build called from Python (not one wait() compiles while the helper is busy)
        if state["after"] and not state["waiting"] and state["depth"] == 0 and d is not None:
            late.add(d.py_func.__module__ + "." + d.py_func.__qualname__)


event.register("numba:compile", Listener())
wait = _warm.wait


def waited(stage):
    state["waiting"] = True
    try:
        wait(stage)
    finally:
        state["waiting"] = False
    state["after"] = True  # classification is over: the helper's stages begin


_warm.wait = waited
code = main(sys.argv[1:])
print("LATE " + ",".join(sorted(late)))
sys.exit(code)
"""


def test_a_cold_build_compiles_no_later_kernel_itself(tmp_path):
    """On a cold cache the helper compiles every kernel of the stages after classification
    (``_warm.GROUPS``): ``make demo``'s build compiles none of them itself (a kernel missing from
    GROUPS, or a stale signature, would be compiled here, serially, on the first run's critical
    path). (``--doors-as-edges`` also compiles ``hygiene._feature_transform`` itself: in the
    helper it made the plain first build 1.5-3 s slower, as the build waits for the helper.)"""
    import pytest

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("numba is off: nothing compiles")
    from pathlib import Path

    demo = Path(__file__).resolve().parent.parent / "maps" / "synth_000.yaml"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    out = subprocess.run([sys.executable, "-c", _LATE_COMPILES, "build", str(demo), "-o", str(tmp_path / "g.graphml"),
                          "-q"], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr
    late = [ln for ln in out.stdout.splitlines() if ln.startswith("LATE ")]
    assert late == ["LATE "], (late, out.stderr[-2000:])
    assert (tmp_path / "g.graphml").is_file()


def test_claims_give_each_kernel_to_one_process(tmp_path):
    from topomap import _warm

    assert _warm._claim("graph", "_dp_split", str(tmp_path))
    assert not _warm._claim("graph", "_dp_split", str(tmp_path))
    assert _warm._claim("graph", "_outer_ring_into", str(tmp_path))
    assert _warm._claim("graph", "_dp_split", None)  # no claims: everyone compiles


def test_the_helper_skips_the_kernels_the_build_claimed(tmp_path):
    """Every kernel but one claimed beforehand: the helper reports both stages and leaves in
    its fresh numba cache only the unclaimed kernel's index (and its callees')."""
    import pytest

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("numba is off: nothing compiles")
    from topomap import _warm

    claims = tmp_path / "claims"
    claims.mkdir()
    for kernels in _warm.GROUPS.values():
        for module, name, _ in kernels:
            if (module, name) != ("relaxation", "_wall_neighbours"):
                (claims / f"{module}.{name}").touch()
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "cache"), TOPOMAP_WARM_HELPER="1", TOPOMAP_WARM_CLAIMS=str(claims))
    out = subprocess.run([sys.executable, "-m", "topomap._warm"], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["relax", "graph"]
    index = sorted(p.name.split("-")[0] for p in (tmp_path / "cache").rglob("*.nbi"))
    assert index == ["relaxation._wall_neighbours"], index
    assert (claims / "relaxation._wall_neighbours").exists()


def test_wait_compiles_from_the_end_what_the_helper_has_not_claimed(tmp_path, monkeypatch):
    """A helper that says nothing for a while: wait("graph") compiles the unclaimed kernels of
    both stages itself, last first, skips those the helper claimed, then returns on its lines."""
    from topomap import _warm

    groups = {"relax": [("m", "a", ""), ("m", "b", "")], "graph": [("m", "c", ""), ("m", "d", ""), ("m", "e", "")]}
    monkeypatch.setattr(_warm, "GROUPS", groups)
    compiled = []
    monkeypatch.setattr(_warm, "_compile", lambda module, name, sig: compiled.append(name))
    claims = tmp_path / "claims"
    claims.mkdir()
    (claims / "m.a").touch()  # the helper's: it is on it
    fake = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(3); print('relax'); print('graph')"],
                            stdout=subprocess.PIPE, bufsize=0)
    monkeypatch.setattr(_warm, "_proc", fake)
    monkeypatch.setattr(_warm, "_claims", str(claims))
    monkeypatch.setattr(_warm, "_done", set())
    monkeypatch.setattr(_warm, "_tried", set())
    _warm.wait("graph")
    assert compiled == ["e", "d", "c", "b"]
    assert _warm._done == {"relax", "graph"}
    assert fake.poll() == 0
    assert not claims.exists()  # removed once the helper is done
