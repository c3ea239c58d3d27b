"""Raw SLAM maps: is the graph made of places? (``../shared/data/realmaps/``, issue 16 part 1)

For every real robot map: build it with the default model (or ``--model``) and doors as
edges, as a new user would, and report

* ``nodes``: graph nodes; ``<1m2``: nodes under 1 m² that are not doorways (``<.25``: under
  0.25 m²); the issue's target is none;
* ``comp``: connected components of the graph with doors as edges, ``comp0`` without;
* ``reach``: reachable free components of at least 1 m², computed here independently of
  ``topomap.hygiene`` (scipy): 8-connected components of the cells where a disc of radius
  ``map.robot_radius_m`` fits (no non-free cell within r + res/2), each with the area of its
  footprint (the free cells within r of its cells);
  the target is comp = comp0 = reach;
* ``excl``: free area that is no place (m²); ``s``/``cpu``: wall and CPU seconds of the build
  (load, hygiene, scans, graph; not the picture);

and writes the overlay of every map to ``--out`` (default ``build/realmaps/``), cut to the
map's known cells: regions tinted by class, the graph on top, free cells that are no place in
lavender.

    python benchmarks/realmaps.py [--model M] [--maps a,b] [--out DIR] [--set K=V]...
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import ROOT, load  # noqa: E402

REALMAPS = ROOT.parent / "shared" / "data" / "realmaps"


def map_paths() -> list[Path]:
    """Each map's YAML when it has one, else its image (map_saver defaults)."""
    out = []
    for png in sorted(REALMAPS.glob("*.png")):
        y = png.with_suffix(".yaml")
        out.append(y if y.exists() else png)
    return out


def reachable_components(free: np.ndarray, *, resolution: float, robot_radius_m: float,
                         min_area_m2: float = 1.0) -> int:
    """Number of disc-reachable free components whose footprint covers ``min_area_m2``."""
    from scipy import ndimage

    eight = np.ones((3, 3), bool)
    f = np.pad(free, 1, constant_values=False)  # off the map is not free
    r = robot_radius_m / resolution
    centre = ndimage.distance_transform_edt(f) >= r + 0.5
    lab, n = ndimage.label(centre, structure=eight)
    if n == 0:
        return 0
    count = 0
    R = int(np.ceil(r)) + 2
    for k, sl in enumerate(ndimage.find_objects(lab), start=1):  # each footprint on its own box
        box = tuple(slice(max(0, s.start - R), s.stop + R) for s in sl)
        near = ndimage.distance_transform_edt(lab[box] != k) <= r + 1e-9
        count += np.count_nonzero(f[box] & near) * resolution**2 >= min_area_m2 - 1e-9
    return int(count)


def crop_to_map(img, state, margin: int = 20):
    """The overlay cut to the known (free or occupied) cells and ``margin`` cells around them:
    SLAM maps are mostly unknown space (the legend in the corner goes with it)."""
    from topomap.grid import UNKNOWN

    known = np.asarray(state) != UNKNOWN
    if not known.any():
        return img
    s = img.size[0] // known.shape[1]
    rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
    r0, r1 = max(0, rows[0] - margin), min(known.shape[0], rows[-1] + 1 + margin)
    c0, c1 = max(0, cols[0] - margin), min(known.shape[1], cols[-1] + 1 + margin)
    return img.crop((c0 * s, r0 * s, c1 * s, r1 * s))


def main() -> None:
    import networkx as nx

    from topomap import render
    from topomap.config import load_config
    from topomap.graph import build_graph
    from topomap.grid import load_map
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.pipeline import build

    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=None)
    ap.add_argument("--maps", default=None, help="comma-separated map stems (default: all)")
    ap.add_argument("--out", default=str(ROOT / "build" / "realmaps"), help="folder for the overlays")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    model = load_model(args.model)
    config = load_config(None, args.set)
    legend = load_legend(None)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = map_paths()
    if args.maps:
        want = set(args.maps.split(","))
        paths = [p for p in paths if p.stem in want]
    # (getattr: the script also measures code from before the hygiene stage, for comparison)
    radius = getattr(config.map, "robot_radius_m", 0.2)
    min_area = getattr(config.map, "min_place_area_m2", 1.0)
    print(f"# real SLAM maps, model {args.model or 'default'}, robot radius {radius} m, {load()}")
    print(f"{'map':20s} {'free m2':>8s} {'nodes':>6s} {'<1m2':>5s} {'<.25':>5s} {'comp':>5s} {'comp0':>5s} "
          f"{'reach':>5s} {'excl m2':>7s} {'s':>6s} {'cpu':>6s}")
    tot = {"nodes": 0, "small": 0, "tiny": 0}
    ok = 0
    for path in paths:
        t, c = time.perf_counter(), time.process_time()
        import logging
        logging.disable(logging.WARNING)  # "assumed resolution ..." for maps without a YAML
        grid = load_map(path)
        logging.disable(logging.NOTSET)
        result = build(grid, model, config, doors_as_edges=True)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        G = result.graph
        G0 = build_graph(result.regions, result.labels, classes=model.classes, confidence=result.confidence,
                         resolution=grid.resolution, to_world=grid.cell_to_world, doors_as_edges=False)
        area = {v: d["area_m2"] for v, d in G.nodes(data=True) if d["label"] != "doorway"}
        small = sum(a < 1.0 for a in area.values())
        tiny = sum(a < 0.25 for a in area.values())
        comp, comp0 = nx.number_connected_components(G), nx.number_connected_components(G0)
        reach = reachable_components(grid.free, resolution=grid.resolution, robot_radius_m=radius,
                                     min_area_m2=min_area)
        places = getattr(result, "places", None)
        excl = places.n_excluded * grid.resolution**2 if places is not None else 0.0
        tot["nodes"] += G.number_of_nodes()
        tot["small"] += small
        tot["tiny"] += tiny
        ok += small == 0 and comp == comp0 == reach
        free_m2 = grid.n_free * grid.resolution**2
        print(f"{path.stem:20s} {free_m2:8.1f} {G.number_of_nodes():6d} {small:5d} {tiny:5d} {comp:5d} {comp0:5d} "
              f"{reach:5d} {excl:7.1f} {wall:6.2f} {cpu:6.2f}", flush=True)
        img = render.render_overlay(grid.state, result.labels, result.regions, G, colours=legend.paint,
                                    to_cell=grid.world_to_cell_float, classes=model.classes,
                                    **({"excluded": places.excluded} if places is not None else {}))
        crop_to_map(img, grid.state).save(out / f"{path.stem}.png")
    share = 100.0 * tot["small"] / max(tot["nodes"], 1)
    print(f"# all maps: {tot['nodes']} nodes, {tot['small']} ({share:.1f} %) under 1 m² (doorways aside), "
          f"{tot['tiny']} under 0.25 m²; {ok} of {len(paths)} maps with no such node and comp = comp0 = reach")
    print(f"# overlays in {out}; {load()}")


if __name__ == "__main__":
    main()
