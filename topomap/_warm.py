"""Compile the later stages' kernels in a second process while a cold first build classifies.

On a clean numba cache a ``topomap build`` spends most of its first run compiling kernels, one
after another on one core. The kernels of the stages after classification (relaxation, then
regions, doors and the graph) do not depend on the map's data, only on their argument types,
which are the same for every build. So when the first kernel of a build has to compile (the
cache is cold: :mod:`topomap._jit` sees numba's compile event), the CLI starts
``python -m topomap._warm``, which compiles those kernels with the explicit signatures below into
the same numba cache, while this process compiles the casting and feature kernels and
classifies. Before each later stage the build waits for the helper to have finished that
stage's kernels (:func:`wait`), and numba then loads them from the cache.

While the build waits for a stage the helper has not finished, it does not sit idle: it
compiles that stage's kernels itself from the end of the list while the helper goes on from the
start, each kernel claimed by one of the two (an exclusive file in a directory of the build's,
:func:`_claim`), so that neither compiles one the other did. On the demo map the build
reached the last stage ~3.5 s before the helper had finished it (load 3 on 2 cores).

Nothing depends on it for correctness: a kernel the helper did not compile (it failed, was
slower, or a signature here is out of date) is compiled by the build itself on first call, as
without the helper. Library calls never start it; only the CLI does (``topomap._notice.stream``
set, a single serial build).
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile

#: Per stage, (module, kernel, signature) in the order the helper compiles them: the top-level
#: kernels the stage calls from Python, with the argument types a build passes (numba type
#: reprs, ``A(dtype, ndim)`` a C-contiguous writable array). Callees compile with them.
GROUPS: dict[str, list[tuple[str, str, str]]] = {
    "relax": [
        ("relaxation", "_initial_planes",
         "(A(float32, 3), A(bool, 2, 'C', True), int64, int64, A(float64, 3), A(bool, 2), A(int64, 1), int64, int64)"),
        ("relaxation", "_row_runs", "(A(bool, 2), int64, A(int64, 1), A(int64, 1), A(int64, 1), bool)"),
        ("relaxation", "_wall_neighbours", "(A(bool, 2), A(uint8, 2))"),
        ("relaxation", "_relax_step", "(A(float64, 3), A(bool, 2), A(uint8, 2), A(float64, 2), A(float64, 2), "
         "A(bool, 2), A(int64, 1), A(int64, 1), A(int64, 1), int64, int64, int64, A(float64, 3), A(float64, 2), "
         "A(float64, 2), A(float64, 1), A(float64, 1))"),
        ("relaxation", "_commit_rows", "(A(float64, 3), A(float64, 4), int64, int64, A(bool, 2), A(int64, 1), "
         "A(int64, 1), A(int64, 1), int64)"),
    ],
    "graph": [
        ("regions", "_label_runs_into", "(A(int64, 2), A(int32, 2), A(int64, 1), A(int64, 1), A(int64, 1), "
         "A(int64, 1), A(int64, 1), bool)"),
        ("regions", "_touching_pairs_into", "(A(int32, 2), int64, A(int64, 1), A(int64, 1), A(float64, 1), "
         "A(float64, 1), A(bool, 1), bool, int64, int64)"),
        ("regions", "_merge_roots", "(A(int64, 1), A(int64, 1), A(int64, 1), A(bool, 1))"),
        ("regions", "_paint", "(A(int32, 2), A(int64, 1), A(int64, 1), A(int64, 2))"),
        ("regions", "_wall_contacts", "(A(int32, 2), A(int64, 1), A(int64, 1))"),
        ("doors", "_nearest_blocking_into", "(A(bool, 2), A(int64, 2), A(int64, 2), A(int32, 2), A(int32, 2), "
         "A(int64, 2), A(float64, 1))"),
        ("doors", "_wall_axes", "(A(bool, 2), int64, A(float64, 2), A(float64, 2))"),
        ("doors", "_door_lines_any", "(A(bool, 2), A(int32, 2), A(int32, 2), A(float64, 2), A(float64, 2), "
         "float64, float64, float64, int64, float64, A(bool, 2), A(float64, 2), A(float64, 2), int64, int64)"),
        ("doors", "_door_band", "(A(bool, 2), A(bool, 2), A(float64, 2), A(float64, 2), int64, float64, "
         "A(bool, 2), int64, int64)"),
        ("doors", "_bands_to_keep", "(A(int32, 2), A(int32, 2), A(bool, 1), A(int64, 1), A(bool, 1))"),
        ("region_classes", "_region_distance", "(A(int32, 2),)"),
        ("region_classes", "_cell_sums", "(A(int32, 2), A(float32, 3), A(float64, 2), A(float64, 2), A(float64, 1), "
         "A(float64, 2), A(float64, 2), A(float64, 2), A(float64, 2), A(int64, 1))"),
        ("graph", "_region_sums_into", "(A(int32, 2), A(float64, 2), A(float64, 1), A(float64, 1), A(float64, 1), "
         "A(int64, 2))"),
        ("graph", "_border_distance_sq_into", "(A(int32, 2), A(int64, 2), A(int64, 1), A(int64, 1), A(int64, 1), "
         "A(float64, 1), A(int64, 2))"),
        ("graph", "_interior_points", "(A(int32, 2), A(int64, 2), A(float64, 1), A(float64, 1), A(int64, 1), "
         "A(float64, 1), A(int64, 2))"),
        ("graph", "_path_lengths_into", "(A(int32, 2), A(bool, 1), A(int64, 2), A(int64, 2), A(int64, 1), "
         "A(int64, 1), A(int64, 1), A(int64, 2), A(float64, 2), A(float64, 1), A(int64, 1), A(float64, 1), "
         "A(bool, 1), A(bool, 1), A(int32, 1), A(float64, 1), int64, int64)"),
        ("graph", "_outer_ring_into", "(A(int32, 2), int32, int64, int64, int64, int64, A(int64, 2), bool, "
         "A(int64, 1), A(int64, 1), A(int64, 1), A(int64, 1), A(int64, 1), A(int64, 1), A(bool, 1), A(float64, 2))"),
        ("graph", "_dp_split", "(A(float64, 2), A(int64, 1), A(int64, 1), A(float64, 1), A(float64, 1), "
         "A(float64, 1), float64, A(int64, 1))"),
    ],
}

_proc: subprocess.Popen | None = None
_done: set[str] = set()
#: The directory of the claims (see :func:`_claim`), shared with the helper through the
#: environment variable ``TOPOMAP_WARM_CLAIMS``.
_claims: str | None = None
#: Kernels this process has tried to claim (won or lost).
_tried: set[tuple[str, str]] = set()


def _claim(module: str, name: str, claims: str | None) -> bool:
    """True for the one process (build or helper) that is first to claim kernel
    ``module.name``: it creates the file ``claims/module.name`` exclusively. Without a claims
    directory (or when it cannot be written) every process may compile everything."""
    if not claims:
        return True
    try:
        os.close(os.open(os.path.join(claims, f"{module}.{name}"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    except OSError:
        return True
    return True


def parse_signature(text: str) -> tuple:
    """The numba argument types of ``text`` (see :data:`GROUPS`)."""
    from numba.core import types

    def A(dtype, ndim, layout="C", readonly=False, aligned=True):  # noqa: N802 - as numba prints it
        return types.Array(dtype, ndim, layout, readonly=readonly, aligned=aligned)

    names = {k: v for k, v in vars(types).items() if isinstance(v, types.Type)}
    names["bool"] = types.boolean
    return tuple(eval(text, {"__builtins__": {}}, {**names, "A": A}))  # noqa: S307 - our own constants


def start() -> None:
    """Start the helper (once per process; never in a helper, nor with numba off)."""
    global _proc, _claims
    if _proc is not None or os.environ.get("TOPOMAP_WARM_HELPER") or os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return
    try:
        _claims = tempfile.mkdtemp(prefix="topomap-warm-")
    except OSError:  # no claims: the build only waits for the helper
        _claims = None
    env = dict(os.environ, TOPOMAP_WARM_HELPER="1", TOPOMAP_WARM_CLAIMS=_claims or "")
    try:
        _proc = subprocess.Popen([sys.executable, "-m", "topomap._warm"], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, bufsize=0)
    except OSError:  # no helper: the build compiles everything itself
        _proc = None
        _remove_claims()
        return
    atexit.register(_stop)


def _remove_claims() -> None:
    global _claims
    if _claims:
        shutil.rmtree(_claims, ignore_errors=True)
    _claims = None


def _stop() -> None:
    """At exit: a helper still compiling (the build failed or ended early) is not left behind."""
    if _proc is not None and _proc.poll() is None:
        _proc.terminate()
        try:
            _proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            _proc.kill()
    _remove_claims()


def wait(stage: str) -> None:
    """Block until the helper has compiled ``stage``'s kernels (or has ended); no-op without one.
    Meanwhile compile the kernels of ``stage`` (and of the stages before it) that the helper has
    not claimed yet, from the last one back."""
    if _proc is None or stage in _done or _proc.stdout is None:
        return
    order = list(GROUPS)
    todo = [k for g in order[:order.index(stage) + 1] if g not in _done for k in GROUPS[g]]
    while stage not in _done:
        todo = [k for k in todo if (k[0], k[1]) not in _tried]
        if todo and not _ready(_proc.stdout):
            module, name, sig = todo[-1]
            _tried.add((module, name))
            if _claim(module, name, _claims):
                _compile(module, name, sig)
            continue
        line = _proc.stdout.readline()  # unbuffered: what select() saw is what is read
        if not line:  # the helper ended (done, or failed: the build compiles what is missing)
            _done.update(order)
            break
        _done.add(line.decode(errors="replace").strip())
    if _done.issuperset(order):
        _proc.wait()
        _remove_claims()


def _ready(stream) -> bool:
    """Whether a line from the helper can be read without blocking (True where select()
    cannot tell: then the build just waits, as without claims)."""
    try:
        import select

        return bool(select.select([stream], [], [], 0)[0])
    except (OSError, ValueError, ImportError):  # pragma: no cover - no select on this stream
        return True


def _compile(module: str, name: str, sig: str) -> None:
    import importlib

    try:
        getattr(importlib.import_module(f"topomap.{module}"), name).compile(parse_signature(sig))
    except Exception:  # noqa: BLE001 - out of date or failing: the build compiles it when it calls it
        pass


def _main() -> int:
    claims = os.environ.get("TOPOMAP_WARM_CLAIMS") or None
    for stage, kernels in GROUPS.items():
        for module, name, sig in kernels:
            if _claim(module, name, claims):
                _compile(module, name, sig)
        print(stage, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
