"""topomap._jit.run_chunks: every chunk once, on a pool of threads kept across calls."""

from __future__ import annotations

import threading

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
