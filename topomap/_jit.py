"""numba entry points of topomap's kernel modules, and the hook of the compile notice.

Every kernel module takes ``njit`` and ``prange`` from here, so that importing any of them
registers one listener on numba's ``numba:compile`` event. numba fires that event only when
it actually compiles (a cache miss), not when it loads a kernel from its cache; the listener
then has :mod:`topomap._notice` say so once (when the CLI asked for it).

What a first run compiles is most of its time (issue 17: the demo build took ~93 s on a clean
cache, ~3.5 s warm), and numba's Python-side typing and lowering dominate it, so the kernels are
written to compile little:

* No ``parallel=True`` on a default build's path: a prange kernel compiles several times slower (the parfor passes and the
  gufunc around the loop). The hot kernels (casting, features, scoring, the relaxation step)
  and the heavier once-per-map passes are plain serial kernels with ``nogil=True`` over a
  range of rows or blocks, and :func:`run_chunks` hands the chunks to threads: the same
  parallelism, the same results (rows are independent), e.g. the features kernel 10.1 ->
  6.8 CPU-s to compile. The cheapest once-per-map kernels are not even chunked (serial time
  on the 2050 x 2314 benchmark map, CPU s per build: ``graph._border_distance_sq`` 0.15,
  ``doors._nearest_blocking`` 0.20, ``doors._wall_axes`` 0.11,
  ``relaxation._row_runs`` / ``_wall_neighbours`` 0.01 each). Training's two prange kernels
  (boosting) and the fixed-direction door lines (``doors.n_directions > 0``) keep prange.
* One specialisation per kernel: one dtype and layout per argument (e.g. labels always int64),
  no unsigned prange indices passed on to callees.
* No array slice assignment from an array in a kernel (``a[:n] = b``): numba compiles a
  formatted shape-mismatch message for it (str, repr, f-strings; ~10 s once per process).
* No ``np.empty`` / ``np.zeros`` / ``np.full`` / ``np.count_nonzero`` / ``.copy()`` in a build's
  kernels: each is an overload that numba compiles once per argument-type combination and
  process (0.1-0.25 CPU-s each, ~1 s for ``np.count_nonzero``). The Python caller allocates the
  outputs and the scratch (per chunk for threaded kernels) and passes them in; a kernel whose
  output size it only knows after a pass counts first (``regions._touching_pairs``). Merging
  two kernels into one compiled function with a phase flag saved nothing measurable (the
  callees compile in full either way), so kernels stay separate where they read better.
* Passes that numpy does as fast are numpy, not kernels (argmax over the classes, the
  relaxed field's argmax and probabilities). Not scipy.ndimage: importing it costs ~0.35 s at
  the start of every build (tests/test_pipeline.py keeps it off the default path), and
  ``np.unique``-style sorts of the whole raster cost more warm than a kernel's compile saves.
"""

from __future__ import annotations

import os
import threading

import numba
from numba import prange
from numba.core import event

from topomap import _notice

__all__ = ["beside_when_warm", "compiled_any", "njit", "num_threads", "prange", "run_beside", "run_chunks"]


def njit(*args, inner: bool = False, **options):
    """``numba.njit`` without the wrappers a kernel does not use.

    numba compiles two entry points around every kernel besides the kernel itself: a C-callable
    one ("cfunc", used only when a kernel is passed as a first-class function value, which
    topomap never does) and the one Python calls (unboxing every argument: ~10 CPU-ms per array
    argument on a cold cache). No kernel gets the first. ``inner=True`` marks a kernel that only
    other kernels call (they call the compiled function directly) and drops the second too:
    **calling an inner kernel from Python crashes the process**; tests/test_jit.py checks that
    every call of one is in a kernel's body. The compiled code is the same either way."""
    options.setdefault("no_cfunc_wrapper", True)
    if inner:
        options["no_cpython_wrapper"] = True
    return numba.njit(*args, **options)


def num_threads() -> int:
    """``numba.get_num_threads()``, without launching numba's threading layer (a native library
    and ``multiprocessing``, ~40 ms of every command) while nothing has used or set it: then
    the number is still numba's configured ``NUMBA_NUM_THREADS``. No kernel of a build runs on
    that layer (:func:`run_chunks` uses Python threads); ``numba.set_num_threads`` launches it,
    and from then on its number counts."""
    try:
        from numba.np.ufunc import parallel

        if not parallel._is_initialized:
            return max(1, int(numba.config.NUMBA_NUM_THREADS))
    except (ImportError, AttributeError):  # pragma: no cover - another numba layout
        pass
    return numba.get_num_threads()


#: Worker threads of :func:`run_chunks`, started once and kept (see there); grown on demand.
_pool = None
_pool_size = 0
_pool_lock = threading.Lock()
_in_worker = threading.local()


def _forget_workers() -> None:
    """In a forked child: the pool's threads did not come along (a submit would wait forever)."""
    global _pool, _pool_size, _pool_lock
    _pool, _pool_size, _pool_lock = None, 0, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_workers)


def _workers(k: int):
    """The pool of ``k`` (or more) worker threads, made or grown on first need."""
    global _pool, _pool_size
    with _pool_lock:
        if _pool is None or _pool_size < k:
            from concurrent.futures import ThreadPoolExecutor

            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool = ThreadPoolExecutor(max_workers=k, thread_name_prefix="topomap-chunks",
                                       initializer=lambda: setattr(_in_worker, "yes", True))
            _pool_size = k
        return _pool


def run_chunks(fn, n: int, size: int) -> None:
    """``fn(lo, hi)`` over ``0..n`` in chunks of ``size``, on :func:`num_threads` threads
    that take the next chunk when done (load balance on a shared machine). ``fn`` calls a
    ``nogil=True`` kernel on independent rows: the threads run it in parallel, and the kernel
    compiles as a plain serial one (a ``parallel=True`` kernel compiles several times slower).

    The calling thread works on the chunks too; the others are a pool of threads started once
    per process: a new ``threading.Thread`` per call made the caller wait until the OS had
    scheduled it (``Thread.start``), ~3 ms a call at load 3 on 2 cores, and a large map's
    build makes ~125 calls (the relaxation's updates, casting, features). Called from a pool
    thread (a chunk that itself calls this), the chunks run serially there."""
    size = max(1, int(size))
    starts = list(range(0, n, size))
    threads = min(num_threads(), len(starts))
    if threads <= 1 or getattr(_in_worker, "yes", False):
        for lo in starts:
            fn(lo, min(n, lo + size))
        return
    lock = threading.Lock()
    it = iter(starts)
    errors: list[BaseException] = []

    def work() -> None:
        while not errors:
            with lock:
                lo = next(it, None)
            if lo is None:
                return
            try:
                fn(lo, min(n, lo + size))
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller
                errors.append(exc)

    pool = _workers(threads - 1)
    helpers = [pool.submit(work) for _ in range(threads - 1)]
    work()
    for h in helpers:
        h.result()
    if errors:
        raise errors[0]


class Beside:
    """A call running on a thread of its own (:func:`run_beside`); :meth:`result` waits for it."""

    def __init__(self, fn) -> None:
        self._value = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(fn,), name="topomap-beside", daemon=True)
        self._thread.start()

    def _run(self, fn) -> None:
        _in_worker.yes = True  # its run_chunks calls run serially here, off the shared pool
        try:
            self._value = fn()
        except BaseException as exc:  # noqa: BLE001 - re-raised by result()
            self._error = exc

    def result(self):
        """The call's return value, once it has finished (its exception is raised here)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def run_beside(fn) -> Beside:
    """Start ``fn()`` on a thread of its own and return at once; ``.result()`` waits for it.

    For work a build needs later that does not depend on the stages running meanwhile: their
    kernels leave part of the two cores idle (serial passes, the Python between chunks), and
    ``fn``'s ``nogil`` kernels fill it. ``fn``'s own :func:`run_chunks` calls run their chunks
    serially on this thread, so that the stages' chunks keep the pool's threads to
    themselves. Results do not depend on the timing (the work is the same, only when it runs
    changes)."""
    return Beside(fn)


#: Whether this process has compiled one of topomap's kernels (a cache miss: a cold numba cache).
_compiled = False


def compiled_any() -> bool:
    """True once this process has compiled one of topomap's kernels (numba's compile event)."""
    return _compiled


class _Inline:
    """A call :func:`beside_when_warm` did not start: :meth:`result` makes it, there and then."""

    def __init__(self, fn) -> None:
        self._fn = fn

    def result(self):
        return self._fn()


def beside_when_warm(fn, when: bool = True):
    """:func:`run_beside` of ``fn`` when ``when`` and numba's cache has been warm so far in this
    process (:func:`compiled_any` false); otherwise ``fn()`` runs at ``.result()``, on the
    caller's thread, where the caller would have run it. On a cold cache ``fn``'s kernels
    would compile on that thread beside the ones the stage compiles meanwhile, while the
    compile helper (:mod:`topomap._warm`) already keeps the other core busy. Either way
    ``.result()`` is ``fn()``'s value (the work is the same, only when it runs changes)."""
    if when and not compiled_any():
        return Beside(fn)
    return _Inline(fn)


class _CompileListener(event.Listener):
    def on_start(self, ev) -> None:
        global _compiled
        _import_arraymath_without_blas_probe()  # before the compiler refreshes its contexts
        dispatcher = ev.data.get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if module.startswith("topomap."):
            _compiled = True
        if _notice._said or (_notice.stream is None and not _notice.start_helper):
            return
        if module.startswith("topomap."):
            _notice.compiling()

    def on_end(self, ev) -> None:
        pass


if not any(isinstance(x, _CompileListener) for x in event._registered.get("numba:compile", ())):
    event.register("numba:compile", _CompileListener())


def _import_arraymath_without_blas_probe() -> None:
    """Import ``numba.np.arraymath`` without its BLAS probe importing ``scipy.linalg``.

    numba imports ``arraymath`` with its typing registries when it refreshes its contexts,
    and ``arraymath`` asks at import whether BLAS is there by importing
    ``scipy.linalg.cython_blas``: all of ``scipy.linalg``, ~0.2 s, for no kernel of topomap's
    uses ``np.dot``. The answer is the same without the import (scipy is a dependency; a
    missing one still answers no); numba's linear-algebra implementations import
    ``scipy.linalg`` themselves when a kernel needs them. Any surprise in numba's internals:
    the plain import.

    Only compiling refreshes the contexts (loading a cached kernel does not:
    :func:`_load_cached_without_refresh`), so this runs at the first compile of a process,
    from the compile listener: numba fires its compile event before the compiler refreshes.
    A warm command never imports ``arraymath`` nor ``numba.np.linalg`` (~0.05 s of every
    command when this ran at import)."""
    import importlib.util
    import sys

    if "numba.np.arraymath" in sys.modules:
        return
    try:
        from numba.np import linalg
    except ImportError:  # pragma: no cover - another numba layout
        return
    real = getattr(linalg, "ensure_blas", None)
    if real is None:  # pragma: no cover - another numba layout
        return
    have_scipy = importlib.util.find_spec("scipy") is not None

    def probe() -> None:
        if not have_scipy:
            raise ImportError("scipy is required for linear algebra")

    linalg.ensure_blas = probe
    try:
        import numba.np.arraymath  # noqa: F401 - registers numba's numpy implementations
    finally:
        linalg.ensure_blas = real



def _load_cached_without_refresh() -> None:
    """Load kernels from numba's cache without first installing every typing registry.

    Before it loads a cached kernel, numba refreshes its target context: that imports and
    installs all of numba's typing and lowering registries (its random generators, typed
    containers, polynomials, jitclass, datetime, ...), ~0.3-0.5 s of every warm command, which
    only compiling uses. A cached kernel is machine code with its own argument wrapper; loading
    it needs the code generator and numba's runtime (NRT), not the registries. numba's
    compiler refreshes the contexts itself before it compiles anything (a cache miss, or a
    kernel without cache), so what is skipped here is done there. Any surprise in numba's
    internals: numba's own method."""
    try:
        from numba.core import caching
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - another numba layout
        return
    real = getattr(caching.Cache, "load_overload", None)
    if real is None or getattr(real, "_topomap", False):  # pragma: no cover
        return

    def load_overload(self, sig, target_context):
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    load_overload._topomap = True
    caching.Cache.load_overload = load_overload


_load_cached_without_refresh()

