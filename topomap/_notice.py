"""The one-line "compiling kernels" notice of the command line (numba-free, so cheap to import).

The CLI sets :data:`stream` (stderr); :mod:`topomap._jit` calls :func:`compiling` when numba
starts compiling one of topomap's kernels, which happens only on a cache miss (a first run, or
after an upgrade). The line is written once per process. Library users get no output unless
they set :data:`stream` themselves.
"""

from __future__ import annotations

#: Where the notice goes (a text stream), or None for no notice.
stream = None

#: The line written (``{s}``: the measured cold-cache time of the demo build, seconds).
MESSAGE = "topomap: compiling kernels for first use (one-time, ~{s} s; later runs load them from numba's cache)..."

#: Seconds of the demo build on a clean cache (benchmarks/first_run.py), shown in the notice.
FIRST_RUN_S = 90

#: Start :mod:`topomap._warm`'s helper process at the first compile (a serial CLI build sets it).
start_helper = False

_said = False


def compiling() -> None:
    """Write the notice to :data:`stream`, once per process."""
    global _said
    if _said or stream is None:
        return
    _said = True
    if start_helper:
        from topomap import _warm

        _warm.start()
    try:
        stream.write(MESSAGE.format(s=FIRST_RUN_S) + "\n")
        stream.flush()
    except (OSError, ValueError):  # a closed or broken stderr is no reason to fail the build
        pass
