"""The ``topomap`` command line (DESIGN §13).

Every subcommand lives in its own module; this one assembles the typer app and runs it
so that every failure is one line on stderr with exit code 1 (bad data) or 2 (usage).
Heavy imports (numba kernels, networkx) happen inside the commands, so ``--help`` is quick.
"""

from __future__ import annotations

import os
import sys

import typer

app = typer.Typer(
    name="topomap",
    help="Semantic topological maps from occupancy grids: place labels by AdaBoost over "
    "simulated laser scans, relaxation, regions, and a graph.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    pretty_exceptions_show_locals=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

def _version(value: bool) -> None:
    if value:
        from topomap import __version__

        print(f"topomap {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(False, "--version", help="Print the version and exit.", callback=_version,
                                 is_eager=True),
) -> None:
    """Semantic topological maps from occupancy grids."""
    if ctx.invoked_subcommand != "build":  # build resumes it after its first map
        resume_collector()


from topomap.cli import (  # noqa: E402  (the modules register their commands on ``app``)
    build,
    evaluate,
    features,
    info,
    scan,
    synth,
    track,
    train,
)

__all__ = ["app", "main", "build", "evaluate", "features", "info", "scan", "synth", "track", "train"]


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``) and return the exit code."""
    try:  # typer >= 0.20 carries its own copy of click
        from typer._click.exceptions import ClickException
    except ImportError:  # pragma: no cover - older typer on top of click
        from click import ClickException

    from topomap.errors import TopomapError

    command = typer.main.get_command(app)
    try:
        result = command.main(args=argv, prog_name="topomap", standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except ClickException as exc:  # usage errors: one line, exit 2
        ctx = getattr(exc, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else "topomap: "
        print(f"{where}error: {exc.format_message()}", file=sys.stderr)
        return 2
    except typer.Abort:
        print("topomap: aborted", file=sys.stderr)
        return 130
    except TopomapError as exc:
        print(f"topomap: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("topomap: interrupted", file=sys.stderr)
        return 130
    return result if isinstance(result, int) else 0


def console_main() -> None:
    """Entry point of the ``topomap`` script (and ``python -m topomap``): :func:`main`, plus the
    one-line notice on stderr when kernels compile (a cold numba cache)."""
    from topomap import _notice

    _notice.stream = sys.stderr
    _notice.on_compile = resume_collector  # a cold cache: compiling makes cyclic garbage
    compile_settings(os.environ)
    blas_settings(os.environ)
    pause_collector()
    code = main()
    exit_now(code)
    sys.exit(code)


def blas_settings(environ) -> None:
    """One OpenBLAS thread (``OPENBLAS_NUM_THREADS``, the BLAS of numpy's and scipy's wheels),
    unless the user set a number. OpenBLAS starts its thread pool when numpy is imported, ~0.03-0.06
    s of every command (``import numpy`` 0.086-0.094 s against 0.114-0.161 s, 4 runs each); a
    build makes no BLAS call worth a thread (its kernels are numba's; numpy's ``dot`` only on
    short vectors: ring orientations, the alignment histogram), nor do train and track. The whole
    build command on a 44 x 34 map (fixed costs only; 15 runs alternating, load 3.7-3.9): CPU
    median 0.98 against 1.04 s, wall 1.38 against 1.50 s. Set before numpy is imported (the
    command's modules do not import it); child processes (the compile helper, ``-j`` workers,
    a local Dask cluster) inherit it. ``import topomap`` leaves a program's environment alone."""
    environ.setdefault("OPENBLAS_NUM_THREADS", "1")


#: Whether :func:`pause_collector` has paused Python's cyclic garbage collector.
_collector_paused = False


def pause_collector() -> None:
    """Pause Python's cyclic garbage collector (``gc.disable``) while the command starts and
    ``topomap build`` builds its first map; :func:`resume_collector` resumes it.

    A command imports ~900 modules (numpy, numba, networkx, typer, pydantic) and the collector
    passes over their objects again and again while it does: 230 young, 21 middle and 2 full
    collections, 0.10-0.18 s of the office_c command (``gc.callbacks``, 3 runs, load 2.6-3.3),
    while the garbage in reference cycles a build leaves is ~1,300 objects (``gc.collect()``
    after it). Not while kernels compile (a cold numba cache): numba's compiler makes cyclic
    garbage, and the first compile resumes the collector (``topomap._notice.on_compile``; the
    demo's cold build in one process peaked at 426 MB without it, 272 MB with it). Only the
    console command does this; :func:`main` and the library leave the collector alone."""
    import gc

    global _collector_paused
    if gc.isenabled():
        gc.disable()
        _collector_paused = True


def resume_collector() -> None:
    """Resume the collector :func:`pause_collector` paused, with everything alive now frozen
    (``gc.freeze``: the modules, kernels and model stay for the whole process; no collection
    passes over them again). Called when a command other than ``build`` starts, and by
    ``build`` after each map and at its first compile, so that a long batch (or train, track,
    ..., or compiling) collects its cycles as usual."""
    import gc

    global _collector_paused
    if _collector_paused:
        _collector_paused = False
        gc.freeze()
        gc.enable()


def exit_now(code: int) -> None:
    """End the command's process at once with ``code``, without the interpreter's teardown.

    A ``topomap build`` leaves ~900 modules loaded (numpy, numba and llvmlite with its compiled
    kernels, networkx, typer, pydantic); clearing them one by one at exit took ~0.2-0.3 s of
    every command (office_c: 0.21-0.33 s between the end of :func:`main` and the end of the
    process, against 0.05-0.07 s here, 5 runs each, load ~2.5). What an exit must do still
    happens: stdout and stderr are flushed, and the ``atexit`` handlers run (logging's flush,
    the compile helper's stop, numba's, multiprocessing's, Dask's), as at a normal exit. Files
    are complete before this (written whole, then renamed). Only the console command does this
    (not :func:`main`, which tests and programs call), and only when no thread of another
    library is still running (non-daemon threads other than :func:`topomap._jit.run_chunks`'
    idle workers): then it returns and the caller exits as usual."""
    import atexit
    import threading

    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if run_exitfuncs is None:  # pragma: no cover - not CPython
        return
    main_thread = threading.main_thread()
    for t in threading.enumerate():
        if t is not main_thread and not t.daemon and not t.name.startswith("topomap-chunks"):
            return
    run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said there
            pass
    os._exit(int(code))


def compile_settings(environ) -> None:
    """LLVM's optimisation level 2 for the kernels a command compiles (``NUMBA_OPT``, numba's
    default 3), unless the user set one. On a cold cache LLVM is about a third of the
    compile time; the demo build from a clean cache took 13.6 s (13.1, 13.6, 14.3) at 2 against
    15.1 s (15.1, 15.0, 15.8) at 3 (``python benchmarks/first_run.py --no-baseline --repeat 3``,
    load 0.4-1.2), while warm builds were as fast (the 2050 x 2314 map's command 5.98-6.79 s
    against 5.77-7.10, office_c 2.13-2.94 against 2.25-2.64, 3 alternations, load ~1.3) and
    outputs are byte-identical: labels, segments and GraphML of the 24 shared maps, 3 SLAM maps
    and the demo, with and without doors as edges. numba reads the variable again before every
    compile, and its cache does not depend on it. Only the command sets it (the compile helper
    it starts inherits it); ``import topomap`` leaves a program's environment alone."""
    environ.setdefault("NUMBA_OPT", "2")
