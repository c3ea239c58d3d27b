"""The one-line "compiling kernels" notice of the command line (numba-free, so cheap to import).

The CLI sets :data:`stream` (stderr); :mod:`topomap._jit` calls :func:`compiling` when numba
starts compiling one of topomap's kernels, which happens only on a cache miss (a first run, or
after an upgrade). The line is written once per process. Library users get no output unless
they set :data:`stream` themselves.
"""

from __future__ import annotations

#: Where the notice goes (a text stream), or None for no notice.
stream = None

#: The line written. No time in it: that depends on the machine and its load
#: (benchmarks/first_run.py measures the demo build's).
MESSAGE = "topomap: compiling kernels for first use (one-time; later runs load them from numba's cache)..."

#: Start :mod:`topomap._warm`'s helper process at the first compile (a serial CLI build sets it).
start_helper = False

#: Called (no arguments) at the first compile, before the notice: the console command resumes
#: Python's garbage collector there (compiling makes cyclic garbage; ``topomap.cli.pause_collector``).
on_compile = None

_said = False


def compiling() -> None:
    """Write the notice to :data:`stream` (and start the helper if asked), once per process."""
    global _said
    if _said or (stream is None and not start_helper):
        return
    _said = True
    if on_compile is not None:
        on_compile()
    if start_helper:
        from topomap import _warm

        _warm.start()
    if stream is None:  # -q: the helper, but no line
        return
    try:
        stream.write(MESSAGE + "\n")
        stream.flush()
    except (OSError, ValueError):  # a closed or broken stderr is no reason to fail the build
        pass
