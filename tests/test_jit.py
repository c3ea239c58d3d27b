"""topomap._jit.run_chunks: every chunk once, on a pool of threads kept across calls."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from topomap import _jit


@pytest.fixture
def three_threads(monkeypatch):
    monkeypatch.setattr(_jit, "num_threads", lambda: 3)


@pytest.mark.parametrize("n, size", [(0, 4), (1, 4), (10, 3), (64, 1), (100, 100), (7, 1000)])
def test_run_chunks_covers_every_index_once(three_threads, n, size):
    seen = []
    lock = threading.Lock()

    def fn(lo, hi):
        with lock:
            seen.append((lo, hi))

    _jit.run_chunks(fn, n, size)
    assert sorted(seen) == [(lo, min(n, lo + size)) for lo in range(0, n, size)]


def test_run_chunks_keeps_its_worker_threads(three_threads):
    names = set()

    def fn(lo, hi):
        names.add(threading.current_thread().name)

    for _ in range(30):
        _jit.run_chunks(fn, 40, 1)
    workers = [t for t in threading.enumerate() if t.name.startswith("topomap-chunks")]
    assert 1 <= len(workers) <= 2  # threads - 1 workers, not one per call
    assert names <= {threading.current_thread().name} | {t.name for t in workers}


def test_run_chunks_nested_and_errors(three_threads):
    out = []
    lock = threading.Lock()

    def inner(lo, hi):
        with lock:
            out.extend(range(lo, hi))

    def outer(lo, hi):  # a chunk that itself runs chunks (serially in a worker): no deadlock
        _jit.run_chunks(lambda a, b: inner(10 * lo + a, 10 * lo + b), 10, 3)

    _jit.run_chunks(outer, 5, 1)
    assert sorted(out) == list(range(50))

    def bad(lo, hi):
        if lo == 6:
            raise ValueError("chunk 6")

    with pytest.raises(ValueError, match="chunk 6"):
        _jit.run_chunks(bad, 10, 2)


def test_run_chunks_in_a_forked_child_makes_its_own_workers():
    # The parent's pool threads do not exist in a child of os.fork (multiprocessing's "fork"):
    # without topomap._jit's at-fork reset the child's first run_chunks would wait forever.
    import os
    import subprocess
    import sys

    if not hasattr(os, "fork"):
        pytest.skip("no fork here")
    code = (
        "import os, signal, threading\n"
        "from topomap import _jit\n"
        "_jit.num_threads = lambda: 3\n"
        "seen = []\n"
        "import time\n"
        "_jit.run_chunks(lambda lo, hi: (time.sleep(0.005), seen.append(lo)), 20, 1)  # both workers busy\n"
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    signal.alarm(20)\n"
        "    got = []\n"
        "    _jit.run_chunks(lambda lo, hi: got.append(lo), 20, 1)\n"
        "    ran = _jit._workers(2).submit(lambda: 41 + 1).result()  # a pool thread runs it\n"
        "    os._exit(0 if sorted(got) == list(range(20)) and ran == 42 else 1)\n"
        "_, status = os.waitpid(pid, 0)\n"
        "print(sorted(seen) == list(range(20)), os.waitstatus_to_exitcode(status))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "0"]


def test_run_beside_returns_raises_and_runs_its_chunks_on_its_own_thread(three_threads):
    names = set()

    def work():
        _jit.run_chunks(lambda lo, hi: names.add(threading.current_thread().name), 20, 1)
        return 42

    job = _jit.run_beside(work)
    assert job.result() == 42
    assert job.result() == 42  # again: the same value
    assert names == {"topomap-beside"}  # serial there, off run_chunks' pool

    def bad():
        raise ValueError("beside")

    with pytest.raises(ValueError, match="beside"):
        _jit.run_beside(bad).result()


def test_beside_when_warm_runs_on_its_own_thread_only_when_warm_and_asked(monkeypatch):
    # Warm (no kernel compiled yet in the process) and asked: run_beside's thread; cold, or not
    # asked: nothing runs until .result(), which calls fn on the caller's thread.
    calls = []

    def work():
        calls.append(threading.current_thread().name)
        return 7

    for cold, when, thread in ((False, True, "topomap-beside"), (True, True, None), (False, False, None)):
        monkeypatch.setattr(_jit, "compiled_any", lambda cold=cold: cold)
        calls.clear()
        job = _jit.beside_when_warm(work, when)
        if thread is None:
            assert calls == []  # not started
        assert job.result() == 7
        assert calls == [thread or threading.current_thread().name]


def _njit_options(fn: ast.FunctionDef) -> dict | None:
    """The keyword options of ``fn``'s ``@njit(...)`` decorator ({} for a bare ``@njit``), or None."""
    for dec in fn.decorator_list:
        call = dec if isinstance(dec, ast.Call) else None
        target = call.func if call else dec
        if getattr(target, "id", getattr(target, "attr", None)) == "njit":
            return {k.arg: k.value for k in (call.keywords if call else []) if k.arg}
    return None


def test_inner_kernels_are_called_only_from_kernels():
    """A kernel made with ``njit(inner=True)`` has no Python entry point (calling it from Python
    crashes the process): every reference to one, in the package, the tests and the benchmarks,
    is in the body of another kernel."""
    root = Path(_jit.__file__).resolve().parent
    trees = {p: ast.parse(p.read_text(), str(p)) for d in (root, root.parent / "tests", root.parent / "benchmarks")
             for p in sorted(d.rglob("*.py"))}
    inner = set()
    for p, tree in trees.items():
        if p.parent != root:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                opts = _njit_options(node)
                if opts and isinstance(opts.get("inner"), ast.Constant) and opts["inner"].value is True:
                    inner.add(node.name)
    assert {"_scan_features", "_search_one", "neighbour8", "find_root"} <= inner

    bad, seen = [], 0

    def visit(node, in_kernel: bool, where: str) -> None:
        nonlocal seen
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            in_kernel = isinstance(node, ast.FunctionDef) and _njit_options(node) is not None
        name = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else None
        if name in inner and isinstance(getattr(node, "ctx", None), ast.Load):
            seen += 1
            if not in_kernel:
                bad.append(f"{where}:{node.lineno} {name}")
        for child in ast.iter_child_nodes(node):
            visit(child, in_kernel, where)

    for p, tree in trees.items():
        visit(tree, False, p.name)
    assert seen >= len(inner)  # every inner kernel is used, and the walk saw the uses
    assert not bad, bad


def test_an_inner_kernel_runs_inside_a_kernel_from_a_cold_and_a_warm_cache(tmp_path):
    """A kernel calling an inner one compiles, runs and loads from numba's cache (a second process)."""
    mod = tmp_path / "inner_mod.py"
    mod.write_text(
        "from topomap._jit import njit\n"
        "@njit(cache=True, inner=True)\n"
        "def _twice(x):\n    return 2 * x\n"
        "@njit(cache=True)\n"
        "def outer(a):\n    s = 0\n    for v in a:\n        s += _twice(v)\n    return s\n")
    code = "import numpy as np, inner_mod; print(inner_mod.outer(np.arange(5)))"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{Path(_jit.__file__).resolve().parents[1]}",
           "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_DISABLE_JIT", None)
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == "20"
    assert any((tmp_path / "cache").rglob("*.nbi"))
