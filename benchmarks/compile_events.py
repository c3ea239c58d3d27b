"""What a first run compiles: numba's compile events per kernel for a cold demo build.

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compile_events.py [--map maps/synth_000.yaml]
                                                                      [--doors-as-edges] [--top 30]

Builds the map in this process through the library (``topomap.build``: no helper process, so
every kernel compiles here, one after another) on whatever numba cache ``NUMBA_CACHE_DIR``
points at: give it a fresh one, or the kernels load from the cache and nothing compiles. A
listener on numba's ``numba:compile`` event records the CPU seconds of each compile, with and
without the compiles nested in it (the callees a kernel compiles first). Prints the kernels by
their own (exclusive) CPU seconds, then the sum, the build's wall and CPU seconds and the load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, load  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--map", default=str(ROOT / "maps" / "synth_000.yaml"))
    ap.add_argument("--doors-as-edges", action="store_true")
    ap.add_argument("--top", type=int, default=30, help="kernels listed (default 30)")
    args = ap.parse_args()
    if not os.environ.get("NUMBA_CACHE_DIR"):
        print("# NUMBA_CACHE_DIR is not set: kernels cached beside the package do not compile", file=sys.stderr)
    from numba.core import event

    stack: list[list] = []
    rows: list[tuple[str, float, float]] = []

    class Listener(event.Listener):
        def on_start(self, ev) -> None:
            stack.append([ev.data["dispatcher"], time.process_time(), 0.0])

        def on_end(self, ev) -> None:
            d, c0, child = stack.pop()
            dt = time.process_time() - c0
            if stack:
                stack[-1][2] += dt
            f = d.py_func
            rows.append((f"{f.__module__}.{f.__qualname__}", dt, dt - child))

    event.register("numba:compile", Listener())
    print(f"# {load()}")
    t, c = time.perf_counter(), time.process_time()
    import topomap

    topomap.build(args.map, doors_as_edges=args.doors_as_edges)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(f"{'own CPU s':>9} {'with callees':>12}  kernel")
    for name, dt, own in sorted(rows, key=lambda r: -r[2])[:args.top]:
        print(f"{own:9.2f} {dt:12.2f}  {name}")
    print(f"{len(rows)} compiles, {sum(r[2] for r in rows):.1f} CPU s in all; build {wall:.1f} s wall, "
          f"{cpu:.1f} s CPU (imports included)")
    print(f"# {load()}")


if __name__ == "__main__":
    main()
