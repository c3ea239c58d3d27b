"""numba entry points of topomap's kernel modules, and the hook of the compile notice.

Every kernel module takes ``njit`` and ``prange`` from here, so that importing any of them
registers one listener on numba's ``numba:compile`` event. numba fires that event only when
it actually compiles (a cache miss), not when it loads a kernel from its cache; the listener
then has :mod:`topomap._notice` say so once (when the CLI asked for it).

What a first run compiles is most of its time (issue 17: the demo build took ~93 s on a clean
cache, ~3.5 s warm), and numba's Python-side typing and lowering dominate it, so the kernels are
written to compile little:

* ``parallel=True`` only where it pays on warm runs. A prange kernel compiles several times
  slower (the parfor passes and the gufunc around the loop). Measured on the 2050 x 2314
  benchmark map with one thread (CPU s per build): the once-per-map kernels
  ``graph._border_distance_sq`` 0.15, ``graph._path_lengths`` 0.24, ``doors._nearest_blocking``
  0.20, ``doors._wall_axes`` 0.11, ``relaxation._row_runs`` / ``_wall_neighbours`` 0.01 each:
  two threads would save at most half of that, so they are serial. Casting, features, scoring
  and the relaxation step (tens of seconds there) and ``_sq_distance``, ``_door_lines_any``,
  ``_quadrant_clearance``, ``_initial_planes`` (0.3-0.5 s) keep it.
* One specialisation per kernel: one dtype and layout per argument (e.g. labels always int64),
  no unsigned prange indices passed on to callees.
* No array slice assignment from an array in a kernel (``a[:n] = b``): numba compiles a
  formatted shape-mismatch message for it (str, repr, f-strings; ~10 s once per process).
* Passes that numpy does as fast are numpy, not kernels (argmax over the classes, the
  relaxed field's argmax and probabilities). Not scipy.ndimage: importing it costs ~0.35 s at
  the start of every build (tests/test_pipeline.py keeps it off the default path), and
  ``np.unique``-style sorts of the whole raster cost more warm than a kernel's compile saves.
"""

from __future__ import annotations

from numba import njit, prange
from numba.core import event

from topomap import _notice

__all__ = ["njit", "prange"]


class _CompileListener(event.Listener):
    def on_start(self, ev) -> None:
        if _notice.stream is None or _notice._said:
            return
        dispatcher = ev.data.get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if module.startswith("topomap."):
            _notice.compiling()

    def on_end(self, ev) -> None:
        pass


if not any(isinstance(x, _CompileListener) for x in event._registered.get("numba:compile", ())):
    event.register("numba:compile", _CompileListener())
