"""Batches of maps: one task per map, run here, on a local process pool, or on Dask.

The work for one map is :func:`build_one`, a plain function of a picklable
:class:`MapTask` that knows nothing about how it is scheduled: it reads the map by path,
builds it through :func:`topomap.api.build`, writes every output by path (whole or not at
all, never over an existing file without ``overwrite``) and returns an :class:`Outcome`.
It never raises for a bad map; the outcome says what went wrong. The runners only decide
where it runs::

    run_serial(tasks)                       # in this process, one map after another
    run_pool(tasks, jobs=2)                 # topomap build -j 2: a local process pool
    run_dask(tasks, "tcp://host:8786")      # --dask: client.map(build_one, tasks)
    run_dask(tasks, "local:2")              # --dask local[:N]: a distributed.LocalCluster

Each runner yields ``(index, outcome)`` as maps finish. The outputs are the same bytes
whichever runner built them.
"""

from __future__ import annotations

import csv
import io
import logging
import os
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator

from topomap.errors import OutputError, TopomapError, UsageError

logger = logging.getLogger(__name__)

DASK_INSTALL = "pip install 'topomap[dask]'"

# numba's default threading layer must not be entered by two threads of one process at
# once; a Dask worker with several threads builds its maps one after another.
_BUILD_LOCK = threading.Lock()


@dataclass(frozen=True)
class BuildOptions:
    """What every map of a batch shares: paths are read where the task runs."""

    model: str | None = None  # model file; None = the shipped default model
    config: str | None = None  # settings YAML
    overrides: tuple[str, ...] = ()  # --set SECTION.KEY=VALUE
    legend: str | None = None  # legend YAML for the label pictures and the overlay
    resolution: float | None = None  # m/cell, overrides the map's
    doors_as_edges: bool = False
    overwrite: bool = False
    skip_existing: bool = False
    threads: int | None = None  # numba threads for the build (None: numba's default)


@dataclass(frozen=True)
class MapTask:
    """One map: where to read it and where each output goes.

    ``outputs`` are ``(format, path)`` pairs, format one of :data:`topomap.api.FORMATS`;
    path ``"-"`` returns the bytes in :attr:`Outcome.stdout` instead of writing a file.
    """

    map_path: str
    outputs: tuple[tuple[str, str], ...]
    options: BuildOptions = field(default_factory=BuildOptions)

    def absolute(self) -> "MapTask":
        """The same task with absolute paths (for workers whose working folder differs)."""

        def ab(p):
            return p if p is None or p == "-" else os.path.abspath(p)

        o = self.options
        opts = replace(o, model=ab(o.model), config=ab(o.config), legend=ab(o.legend))
        return MapTask(ab(self.map_path), tuple((f, ab(p)) for f, p in self.outputs), opts)


@dataclass(frozen=True)
class Outcome:
    """What became of one map: ``status`` ``ok`` | ``failed`` | ``skipped``."""

    map_path: str
    status: str
    error: str = ""
    seconds: float | None = None  # wall time of the whole task (load, build, write)
    regions: dict[str, int] = field(default_factory=dict)  # class -> number of regions
    edges: int | None = None
    outputs: tuple[tuple[str, str], ...] = ()  # (format, path) of every output asked for
    written: tuple[str, ...] = ()  # the paths this task wrote
    stdout: bytes | None = None  # the graph, for -o -

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    def message(self) -> str:
        """The one line the CLI prints for this map."""
        if self.status == "failed":
            return self.error
        if self.status == "skipped":
            return f"{self.map_path}: skipped, its outputs exist (--skip-existing)"
        parts = ", ".join(f"{n} {c}" for c, n in sorted(self.regions.items()) if n)
        graph = next((p for f, p in self.outputs if f in ("graphml", "json", "geojson")), None)
        where = "stdout" if graph == "-" else (graph or "no graph file")
        n = sum(self.regions.values())
        return f"{self.map_path}: {n} regions ({parts}), {self.edges} edges → {where} in {self.seconds:.2f} s"


def _failed(task: MapTask, message: str, t0: float) -> Outcome:
    return Outcome(task.map_path, "failed", error=message, seconds=time.perf_counter() - t0,
                   outputs=task.outputs)


def build_one(task: MapTask, progress: Callable[[str, float], None] | None = None) -> Outcome:
    """Build one map and write its outputs; the result says how it went. Never raises
    :class:`TopomapError`: a bad map, model, setting or output is a failed outcome whose
    ``error`` is the one-line message."""
    t0 = time.perf_counter()
    try:
        with _BUILD_LOCK:
            return _build_one(task, progress, t0)
    except TopomapError as exc:
        return _failed(task, str(exc), t0)
    except MemoryError:
        return _failed(task, f"{task.map_path}: out of memory", t0)
    except OSError as exc:  # e.g. a folder we may not write to
        where = exc.filename or task.map_path
        return _failed(task, f"{where}: {exc.strerror or exc.__class__.__name__}", t0)


def _build_one(task: MapTask, progress, t0: float) -> Outcome:
    from topomap import api
    from topomap.config import load_config
    from topomap.io import atomic_write, check_writable
    from topomap.simplegraph import Graph as SimpleGraph

    opts = task.options
    if opts.threads:
        import numba

        numba.set_num_threads(max(1, min(int(opts.threads), numba.config.NUMBA_NUM_THREADS)))
    todo = [(f, p) for f, p in task.outputs
            if not (opts.skip_existing and p != "-" and Path(p).exists())]
    if task.outputs and not todo:
        return Outcome(task.map_path, "skipped", outputs=task.outputs)
    for _, p in todo:
        check_writable(Path(p), overwrite=opts.overwrite)
    cfg = load_config(opts.config, opts.overrides)
    model = api.load_model(opts.model)
    legend = api.load_legend(opts.legend)  # a bad --legend is an error even if unused
    if any(f in ("labels", "raw_labels", "overlay") for f, _ in todo):
        api.check_legend(legend, model.classes)
    grid = api.load_map(task.map_path, resolution=opts.resolution, max_cells=cfg.map.max_cells)
    # The graph only goes into the files: networkx's interface without its import (~0.1 s).
    tm = api.build_loaded(grid, model, cfg, doors_as_edges=opts.doors_as_edges,
                          model_name=opts.model or "default model", progress=progress, graph_class=SimpleGraph)
    blobs = [(p, tm.encode(f, legend=legend)) for f, p in todo]
    written, stdout = [], None
    for p, data in blobs:
        if p == "-":
            stdout = data
        else:
            atomic_write(p, data, overwrite=opts.overwrite)
            written.append(p)
    return Outcome(task.map_path, "ok", seconds=time.perf_counter() - t0, regions=tm.counts(),
                   edges=tm.graph.number_of_edges(), outputs=task.outputs, written=tuple(written),
                   stdout=stdout)


# ----------------------------------------------------------------------------- runners

def run_serial(tasks: list[MapTask], *, progress: Callable[[int, str, float], None] | None = None
               ) -> Iterator[tuple[int, Outcome]]:
    """In this process, one map after another; ``progress(index, stage, fraction)``."""
    for i, task in enumerate(tasks):
        tell = None if progress is None else (lambda stage, frac, i=i: progress(i, stage, frac))
        yield i, build_one(task, tell)


def _pool_init(threads: int | None) -> None:
    if threads:
        import numba

        numba.set_num_threads(threads)


def run_pool(tasks: list[MapTask], *, jobs: int) -> Iterator[tuple[int, Outcome]]:
    """A local pool of ``jobs`` processes (``-j``). A worker process that dies takes its map
    with it: the unfinished maps are run again, each alone at the last, so that only the map
    that killed its process is reported."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = list(range(len(tasks)))
    rounds = 0
    while pending:
        rounds += 1
        alone = rounds > 2  # third round: one map per pool, to find which map kills its worker
        groups = [[i] for i in pending] if alone else [pending]
        pending = []
        for group in groups:
            workers = 1 if alone else max(1, min(jobs, len(group)))
            threads = tasks[group[0]].options.threads
            with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_pool_init,
                                     initargs=(threads,)) as pool:
                futures = {pool.submit(build_one, tasks[i]): i for i in group}
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        yield i, fut.result()
                    except BrokenProcessPool:
                        if alone:
                            yield i, _failed(tasks[i], f"{tasks[i].map_path}: the worker process died "
                                             "while building it", time.perf_counter())
                        else:
                            pending.append(i)
                    except Exception as exc:  # noqa: BLE001 - a bug in one map must not stop the batch
                        yield i, _failed(tasks[i], f"{tasks[i].map_path}: {exc.__class__.__name__}: {exc}",
                                         time.perf_counter())
        pending.sort()


def parse_dask(address: str) -> tuple[str, int | None]:
    """``--dask`` → ``("local", n_workers or None)`` or ``("remote", None)``; UsageError if bad."""
    if address == "local" or address.startswith("local:"):
        _, _, n = address.partition(":")
        if not n:
            return "local", None
        try:
            k = int(n)
        except ValueError:
            k = 0
        if k < 1:
            raise UsageError(f"--dask {address}: expected local or local:N with N >= 1 workers")
        return "local", k
    if "://" not in address or address.endswith("://"):
        raise UsageError(f"--dask {address}: expected a scheduler address like tcp://host:8786, or local[:N]")
    return "remote", None


def import_dask():
    """The ``distributed`` module, or UsageError saying how to install it."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError(f"--dask needs dask and distributed, which are not installed: {DASK_INSTALL}") from None
    return distributed


def dask_client(address: str, *, n_workers: int | None = None):
    """A ``distributed.Client`` on the scheduler at ``address``, or on a LocalCluster of
    ``n_workers`` single-threaded worker processes for ``local[:N]``; returns
    ``(client, cluster or None)``. TopomapError (exit 1) when the scheduler is unreachable."""
    import dask

    distributed = import_dask()
    kind, n = parse_dask(address)
    if kind == "local":
        n = n_workers or n or max(1, (os.cpu_count() or 1))
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
        return distributed.Client(cluster), cluster
    timeout = dask.config.get("distributed.comm.timeouts.connect")
    try:
        client = distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        why = " ".join(str(exc).split()) or exc.__class__.__name__
        raise TopomapError(f"--dask {address}: cannot reach the Dask scheduler ({why[:200]}); "
                           "is `dask scheduler` running there?") from None
    return client, None


def _task_key(i: int, task: MapTask) -> str:
    import uuid

    return f"topomap-build-{Path(task.map_path).stem}-{i}-{uuid.uuid4().hex[:8]}"


def run_dask(tasks: list[MapTask], address: str, *, client=None) -> Iterator[tuple[int, Outcome]]:
    """On Dask: ``client.submit(build_one, task)``, one task per map. At most as many maps are
    in flight as the workers have threads, so a worker holds only the map it is building: a
    worker that dies takes that one map with it (``KilledWorker``, once the scheduler's
    ``allowed-failures`` retries are spent), which is reported failed, and the others go on."""
    own = client is None
    cluster = None
    if own:
        client, cluster = dask_client(address)
    try:
        from distributed import as_completed

        remote = [t.absolute() for t in tasks]
        todo = list(range(len(tasks)))
        todo.reverse()
        running = as_completed()
        index = {}

        def fill() -> None:
            slots = max(1, sum(client.nthreads().values())) - running.count()
            while todo and slots > 0:
                i = todo.pop()
                fut = client.submit(build_one, remote[i], key=_task_key(i, tasks[i]), pure=False, retries=0)
                index[fut.key] = i
                running.add(fut)
                slots -= 1

        fill()
        for fut in running:
            i = index.pop(fut.key)
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, a lost connection, a bug
                why = "the worker died while building it" if exc.__class__.__name__ == "KilledWorker" \
                    else f"{exc.__class__.__name__}: {' '.join(str(exc).split())[:200]}"
                outcome = _failed(tasks[i], f"{tasks[i].map_path}: {why}", time.perf_counter())
            else:
                # Report the paths as the user gave them.
                outcome = replace(outcome, map_path=tasks[i].map_path, outputs=tasks[i].outputs)
            fut.release()
            yield i, outcome
            fill()
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


# ----------------------------------------------------------------------------- summary

SUMMARY_OUTPUTS = ("graph", "segments", "labels", "raw_labels", "overlay")


def summary_csv(outcomes: Iterable[Outcome], classes: Iterable[str]) -> bytes:
    """One row per map: map, status, error, seconds, regions, edges, regions of each class,
    and the path of each output (empty when not asked for)."""
    classes = list(classes)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["map", "status", "error", "seconds", "regions", "edges",
                *(f"regions_{c}" for c in classes), *SUMMARY_OUTPUTS])
    for o in outcomes:
        paths = {("graph" if f in ("graphml", "json", "geojson") else f): p for f, p in o.outputs}
        built = o.status == "ok"
        w.writerow([
            o.map_path, o.status, o.error,
            f"{o.seconds:.3f}" if o.seconds is not None and o.status != "skipped" else "",
            sum(o.regions.values()) if built else "", o.edges if built else "",
            *((o.regions.get(c, 0) if built else "") for c in classes),
            *(paths.get(k, "") for k in SUMMARY_OUTPUTS),
        ])
    return buf.getvalue().encode()


def check_summary(path: Path, *, overwrite: bool) -> None:
    """OutputError before any work if the summary could not be written."""
    from topomap.io import check_writable

    if str(path) == "-":
        raise OutputError("--summary -: give a file name (stdout carries the graph)")
    check_writable(path, overwrite=overwrite)
