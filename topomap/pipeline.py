"""``build``: grid + model + settings → labels, regions and the topological graph.

Chains the stages of DESIGN §2–§8 and does no I/O of its own. Scans are simulated,
turned into features and classified block by block, so only the class histograms z
(one small vector per free cell) are ever held for the whole map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from topomap import __version__
from topomap.config import Config
from topomap.grid import Grid

#: The class that geometric door detection paints (when the model has it).
DOOR_CLASS = "doorway"


def class_argmax(p: np.ndarray, free: np.ndarray, k: int) -> np.ndarray:
    """``(H, W) int16``: on free cells the index of the largest of ``p[r, c, :k]`` (the first
    one on ties, like ``np.argmax``), −1 elsewhere. ``p (H, W, L)`` finite, ``L >= k``.
    numpy, not a kernel: run once per map, it is not worth a compile on the first run."""
    out = np.argmax(np.asarray(p)[:, :, :k], axis=2).astype(np.int16)
    out[~np.asarray(free, dtype=np.bool_)] = -1
    return out


def door_settings(config: Config) -> dict:
    """Keyword arguments of :func:`topomap.doors.detect_doors` from ``config.doors``."""
    d = dict(config.to_dict()["doors"])
    d.pop("enabled")
    d["robot_radius_m"] = config.map.robot_radius_m if d.pop("robot_sides") else 0.0
    d.pop("drop_one_sided")
    return d


@dataclass(frozen=True, eq=False)
class BuildResult:
    """Everything ``build`` computed.

    ``z (H, W, K) float32`` classifier histograms (0 off free cells); ``raw_labels``,
    ``relaxed_labels``, ``labels`` (after correction) ``(H, W) int16`` with −1 off free
    cells; ``regions`` the final regions; ``graph`` the networkx graph; ``segments (H, W)
    int32`` the node id of every free cell (0 elsewhere; with doors as edges, the cells of a
    doorway that became an edge go to the nearest region it joins); ``seconds`` per stage;
    ``places`` which free cells are places (:class:`topomap.hygiene.Places`): the others
    (specks, ray leaks) are −1 in the label rasters and 0 in ``segments``, like walls.
    """

    z: np.ndarray
    raw_labels: np.ndarray
    relaxed_labels: np.ndarray
    labels: np.ndarray
    confidence: np.ndarray
    regions: object
    graph: object
    segments: np.ndarray
    relax_iterations: int
    seconds: dict[str, float] = field(default_factory=dict)
    places: object = None
    #: labels after correction and geometric doors, before the region classes (``labels`` when
    #: the region step did not run).
    corrected_labels: np.ndarray | None = None


def iter_feature_blocks(blocking: np.ndarray, rows: np.ndarray, cols: np.ndarray, *, resolution: float,
                        config: Config, spec, noise_std: float = 0.0, rng=None, caster=None):
    """Simulated scans at the given cells, block by block, as features: ``(start, X)``
    with ``X (n, F) float32`` for cells ``start .. start + n``. ``caster``: the map's
    :func:`topomap.raycast.prepare_caster`, when it is reused across calls."""
    from topomap.features import compute_features
    from topomap.raycast import iter_scan_blocks

    for start, ranges in iter_scan_blocks(
        blocking, rows, cols, resolution=resolution, n_beams=config.scan.n_beams,
        max_range=config.scan.max_range_m, block_size=config.scan.block_size, noise_std=noise_std, rng=rng,
        reuse=True,  # each block's ranges become features before the next block is cast
        caster=caster,
    ):
        yield start, compute_features(ranges, spec=spec)


def scan_blocking(grid: Grid, config: Config) -> np.ndarray:
    """``(H, W) bool``: the cells that stop a build's simulated beams. Occupied (and, with
    ``map.unknown_blocks_beams``, unknown) cells, except small free-standing objects
    (:func:`topomap.hygiene.free_standing`, ``map.clutter_max_diameter_m``): chairs, bins and
    pillars standing alone are transparent to the scans, since the training buildings have
    none and a room ringed by chairs should scan like the room."""
    from topomap.hygiene import free_standing

    blocking = grid.blocking(unknown_blocks=config.map.unknown_blocks_beams)
    if config.map.clutter_max_diameter_m > 0:
        blocking &= ~free_standing(blocking, resolution=grid.resolution,
                                   max_diameter_m=config.map.clutter_max_diameter_m)
    return blocking


def classify_cells(grid: Grid, model, config: Config, *, progress: Callable[[float], None] | None = None,
                   exact: bool | None = None, return_state: bool = False):
    """Class histograms z (H, W, K) float32 for every free cell (eq. 1.5).

    ``scan.exact`` (or ``exact=True``) casts and classifies every free cell; ``scan.exact:
    false`` classifies a coarse lattice refined where the class changes (:mod:`topomap.lattice`,
    settings ``scan.lattice_spacing_m`` and ``scan.lattice_margin``). With ``return_state`` also
    the lattice's ``(H, W) uint8`` state (1 computed exactly, 2 filled, 0 not free).
    """
    from topomap.lattice import lattice_levels, refine_lattice
    from topomap.raycast import prepare_caster

    free = grid.free
    k = len(model.classes)
    blocking = scan_blocking(grid, config)
    exact = config.scan.exact if exact is None else bool(exact)
    caster = None

    def histograms(rows, cols):
        nonlocal caster
        if caster is None:
            caster = prepare_caster(blocking, resolution=grid.resolution, n_beams=config.scan.n_beams,
                                    max_range=config.scan.max_range_m)
        out = np.empty((len(rows), k), dtype=np.float32)
        for start, X in iter_feature_blocks(blocking, rows, cols, resolution=grid.resolution, config=config,
                                            spec=model.features, caster=caster):
            out[start:start + len(X)] = model.histogram(X)
        return out

    levels = 0 if exact else lattice_levels(config.scan.lattice_spacing_m, grid.resolution)
    z, state = refine_lattice(free, histograms, k, levels=levels, margin=config.scan.lattice_margin,
                              progress=progress)
    return (z, state) if return_state else z


def build(grid: Grid, model, config: Config, *, doors_as_edges: bool = False, model_name: str = "model",
          progress: Callable[[str, float], None] | None = None, graph_class=None) -> BuildResult:
    """Run the whole pipeline on one map.

    With ``map.align: auto`` (default ``off``) a map whose walls run clearly off the grid's axes
    is built in the frame of its walls and the answer carried back to ``grid``
    (:mod:`topomap.align`); every output is on ``grid`` either way.

    Raises ModelError (naming ``model_name``) when the model was trained with other scan or
    feature settings than ``config``. ``graph_class``: see :func:`topomap.graph.build_graph`.
    """
    from topomap.align import align_summary, carry_back, choose_angle, rotate_grid
    from topomap.hygiene import find_places, place_grid

    model.check_settings(config, where=model_name)
    tell = progress or (lambda _stage, _frac: None)
    seconds = {}
    t = time.perf_counter()
    places = find_places(grid.state, resolution=grid.resolution, robot_radius_m=config.map.robot_radius_m,
                         min_area_m2=config.map.min_place_area_m2)
    grid = place_grid(grid, places)  # from here on, free cells that are no place are unknown
    seconds["places"] = time.perf_counter() - t
    t = time.perf_counter()
    angle, estimate = choose_angle(grid.free, config.map.align, min_angle_deg=config.map.align_min_deg)
    work = grid
    alignment = None
    if angle != 0.0:
        alignment = rotate_grid(grid, angle, unknown_blocks_beams=config.map.unknown_blocks_beams)
        work = alignment.grid
    seconds["align"] = time.perf_counter() - t
    out = _segment(work, model, config, tell, seconds)
    if alignment is not None:
        t = time.perf_counter()
        back = carry_back(alignment, places.mask, z=out["z"], raw_labels=out["raw"],
                          relaxed_labels=out["relaxed"], labels=out["labels"],
                          corrected_labels=out["corrected"], confidence=out["conf"], regions=out["regions"])
        out.update(z=back.z, raw=back.raw_labels, relaxed=back.relaxed_labels, labels=back.labels,
                   corrected=back.corrected_labels, conf=back.confidence, regions=back.regions)
        seconds["align"] += time.perf_counter() - t
    regions, labels = out["regions"], out["labels"]

    t = time.perf_counter()
    from topomap.graph import build_graph

    attrs = graph_attributes(grid, model, config, doors_as_edges=doors_as_edges)
    attrs["align"] = align_summary(config.map.align, angle, estimate)
    # The node id raster depends only on which regions stay nodes (graph_nodes): on a thread of
    # its own while the graph is built (warm cache; checked against the graph's nodes).
    from topomap._jit import beside_when_warm

    nodes = graph_nodes(regions, model.classes, doors_as_edges=doors_as_edges)
    early = beside_when_warm(lambda: segments_of_nodes(regions.ids, nodes))
    graph = build_graph(
        regions, labels, classes=model.classes, confidence=out["conf"], resolution=grid.resolution,
        to_world=grid.cell_to_world, doors_as_edges=doors_as_edges, graph_attrs=attrs, graph_class=graph_class,
    )
    segments = early.result()
    if sorted(int(v) for v in graph.nodes) != nodes.tolist():
        segments = node_segments(regions.ids, graph)
    seconds["graph"] = time.perf_counter() - t
    tell("graph", 1.0)
    return BuildResult(out["z"], out["raw"], out["relaxed"], labels, out["conf"], regions, graph, segments,
                       out["iterations"], seconds, places=places, corrected_labels=out["corrected"])


def _segment(grid: Grid, model, config: Config, tell, seconds: dict) -> dict:
    """Classification, relaxation, correction, geometric doors and region classes on ``grid``
    (its free cells are the places): the rasters and regions :func:`build` turns into a graph."""
    from topomap.doors import detect_doors
    from topomap.regions import correct_labels, find_regions
    from topomap.relaxation import compatibilities, relax_field

    free = grid.free
    doors = config.doors.enabled and DOOR_CLASS in model.classes
    if doors:
        # The doors' geometry depends on the walls alone: on a thread of its own while the map
        # is classified and relaxed, whose passes leave part of the two cores idle (not on a cold
        # numba cache, where the second process compiles the door kernels: topomap._warm).
        from topomap._jit import beside_when_warm
        from topomap.doors import door_geometry

        blocking = grid.blocking(unknown_blocks=config.map.unknown_blocks_beams)
        settings = door_settings(config)
        geometry_settings = {k: v for k, v in settings.items() if k != "min_side_area_m2"}

        def geometry_here():
            return door_geometry(blocking, resolution=grid.resolution, **geometry_settings)

        early = beside_when_warm(geometry_here, settings["n_directions"] == 0)
    region_classes = config.region_classes.enabled and model.region_classifier is not None
    if region_classes:
        # The region features' distances to the walls depend on the free cells alone (the
        # regions cover them exactly): beside the classification too (~45 ms serial on the
        # 2050 x 2314 benchmark map), on a warm cache.
        from topomap._jit import beside_when_warm
        from topomap.region_classes import free_distance

        free_dist = beside_when_warm(lambda: free_distance(free))
    t = time.perf_counter()
    z = classify_cells(grid, model, config, progress=lambda f: tell("classify", f))
    seconds["classify"] = time.perf_counter() - t
    raw = class_argmax(z, free, z.shape[2])

    t = time.perf_counter()
    R = compatibilities(model.p_label, model.p_cond)
    relaxation = relax_field(z, free, R, n_iter=config.relaxation.iterations, tol=config.relaxation.tolerance,
                             freeze=config.relaxation.freeze)
    iterations = relaxation.n_iter
    # The wall label never wins on a free cell: argmax over the classes only.
    relaxed = relaxation.argmax(len(model.classes))
    seconds["relax"] = time.perf_counter() - t
    tell("relax", 1.0)

    t = time.perf_counter()
    rc = config.regions

    def correct(x):
        return correct_labels(
            x, classes=model.classes, resolution=grid.resolution,
            min_room_area_m2=rc.min_room_area_m2, min_door_area_m2=rc.min_door_area_m2,
            max_door_area_m2=rc.max_door_area_m2 or None, max_enclosed_area_m2=rc.max_enclosed_area_m2,
            open_border_m=rc.open_border_m,
            join_enclosed_corridors=rc.join_enclosed_corridors, corridor_open_share=rc.corridor_open_share,
            join_corridor_bands=rc.join_corridor_bands,
        ).astype(np.int16)

    labels = correct(relaxed)
    if doors:
        # Openings in walls between two spaces that the classifier joined become doorways,
        # then the correction runs again (small pieces a door cut off rejoin their space).
        door_class = model.classes.index(DOOR_CLASS)
        td = time.perf_counter()
        geometry = early.result()
        door = detect_doors(blocking, labels, resolution=grid.resolution, door_label=door_class, geometry=geometry,
                            **settings) & free
        seconds["doors"] = time.perf_counter() - td
        if door.any():
            labels = correct(np.where(door, door_class, labels).astype(np.int16))
        if config.doors.drop_one_sided:
            # A doorway region that joins nothing (the robot gets round it) takes its main
            # neighbour's label, then the correction runs again.
            from topomap.doors import one_sided_doorways
            from topomap.regions import absorb_regions

            gone = one_sided_doorways(blocking, labels, door_label=door_class, resolution=grid.resolution,
                                      robot_radius_m=settings["robot_radius_m"], geometry=geometry)
            if gone.any():
                labels = correct(absorb_regions(labels, gone))
    regions = find_regions(labels)
    seconds["regions"] = time.perf_counter() - t
    corrected = labels
    if region_classes:
        # Each non-doorway region takes the class its votes and shape say (issue 19). The
        # regions stay as segmentation found them (region_classes.merge: false), or regions of
        # the same class that now touch become one.
        from topomap.region_classes import apply_region_classes, relabel_regions

        t = time.perf_counter()
        labels = apply_region_classes(regions, labels, z, model.region_classifier, resolution=grid.resolution,
                                      free_dist=free_dist.result())
        if not np.array_equal(labels, corrected):
            regions = find_regions(labels) if config.region_classes.merge else relabel_regions(regions, labels)
        if not config.region_classes.merge and config.region_classes.merge_open_m > 0:
            from topomap.regions import merge_open_regions

            door = model.classes.index(DOOR_CLASS) if DOOR_CLASS in model.classes else -1
            regions = merge_open_regions(regions, min_border=config.region_classes.merge_open_m / grid.resolution,
                                         min_open_share=config.region_classes.merge_open_share, exclude_label=door)
        seconds["region_classes"] = time.perf_counter() - t
    conf = relaxation.probability(labels)
    return {"z": z, "raw": raw, "relaxed": relaxed, "labels": labels, "corrected": corrected, "conf": conf,
            "regions": regions, "iterations": iterations}


def graph_nodes(regions, classes, *, doors_as_edges: bool, door_class: str = DOOR_CLASS) -> np.ndarray:
    """``(m,) int64``, sorted: the region ids that :func:`topomap.graph.build_graph` keeps as
    nodes. All of them; with doors as edges, less each ``door_class`` region with two or more
    neighbours of other classes (``graph._doors_to_edges``: such a door becomes edges between
    them; removing one door changes no other door's neighbours of other classes)."""
    n = regions.n
    keep = np.ones(n + 1, dtype=bool)
    keep[0] = False
    classes = [str(c) for c in classes]
    if doors_as_edges and door_class in classes and regions.pairs.shape[0]:
        is_door = np.r_[False, np.asarray(regions.label) == classes.index(door_class)]
        a = regions.pairs[:, 0].astype(np.int64)
        b = regions.pairs[:, 1].astype(np.int64)
        others = (np.bincount(a[~is_door[b]], minlength=n + 1)
                  + np.bincount(b[~is_door[a]], minlength=n + 1))  # neighbours of other classes
        keep &= ~(is_door & (others >= 2))
    return np.flatnonzero(keep).astype(np.int64)


def node_segments(ids: np.ndarray, graph) -> np.ndarray:
    """Region ids → node ids per cell: cells of regions that are no node (doorways turned
    into edges) take the id of the nearest cell of a region that is one."""
    return segments_of_nodes(ids, [int(v) for v in graph.nodes])


def segments_of_nodes(ids: np.ndarray, nodes) -> np.ndarray:
    """:func:`node_segments` with the graph's node ids ``nodes`` (any iterable of ints)."""
    n = int(ids.max())
    is_node = np.zeros(n + 1, dtype=bool)
    is_node[[int(v) for v in nodes if 0 < int(v) <= n]] = True
    is_gone = ~is_node
    is_gone[0] = False  # (is_node[0] is False too: id 0 is no region)
    gone = is_gone[ids]
    if not gone.any():
        return ids
    keep = is_node[ids]
    if not keep.any():
        return ids
    from topomap.hygiene import nearest_cells  # scipy.ndimage's feature transform, without importing it

    H, W = ids.shape
    out = ids.copy()
    # The bounding box of each region that went, in the order of their ids.
    rr, cc = np.nonzero(gone)
    lab = ids[rr, cc]
    order = np.argsort(lab, kind="stable")
    lab, rr, cc = lab[order], rr[order], cc[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    boxes = zip(lab[starts].tolist(), np.minimum.reduceat(rr, starts).tolist(),
                (np.maximum.reduceat(rr, starts) + 1).tolist(), np.minimum.reduceat(cc, starts).tolist(),
                (np.maximum.reduceat(cc, starts) + 1).tolist())
    whole = None
    # One small distance transform per region that went: its box grown by its own size holds
    # every kept cell within that distance of it (a doorway touches the regions it joins), so
    # a nearest kept cell found within the growth is a nearest one of the whole map.
    for i, r0, r1, c0, c1 in boxes:
        pad = max(r1 - r0, c1 - c0) + 2
        R0, R1, C0, C1 = max(0, r0 - pad), min(H, r1 + pad), max(0, c0 - pad), min(W, c1 + pad)
        sub_keep = keep[R0:R1, C0:C1]
        g = ids[R0:R1, C0:C1] == i
        if sub_keep.any():
            ri, ci = nearest_cells(sub_keep)
            gr, gc = np.nonzero(g)
            d2 = (ri[gr, gc].astype(np.int64) - gr) ** 2 + (ci[gr, gc].astype(np.int64) - gc) ** 2
            if d2.max() > pad * pad:  # (the distance > pad: integers, so exactly when d² > pad²)
                sub_keep = None
        else:
            sub_keep = None
        if sub_keep is None:  # nothing near enough in the box: the whole map
            R0, R1, C0, C1 = 0, H, 0, W
            g = ids == i
            if whole is None:
                whole = nearest_cells(keep)
            ri, ci = whole
        sub = out[R0:R1, C0:C1]
        sub[g] = ids[R0:R1, C0:C1][ri[g], ci[g]]
    return out


def graph_attributes(grid: Grid, model, config: Config, *, doors_as_edges: bool) -> dict:
    """Graph-level metadata: the map, the model, the settings, the version (DESIGN §10)."""
    meta = grid.meta
    prov = model.provenance or {}
    return {
        "topomap_version": __version__,
        "map": {
            "source": meta.source.name,
            "image": meta.image.name,
            "width": int(grid.shape[1]),
            "height": int(grid.shape[0]),
            "resolution": float(grid.resolution),
            "origin": [float(v) for v in grid.origin],
            "frame": "map",
        },
        "model": {
            "classes": list(model.classes),
            "order": list(model.decision_list.classes),
            "topomap_version": prov.get("topomap_version"),
            "maps": [m.get("name") for m in prov.get("maps", [])],
            "seed": prov.get("seed"),
            "region_classes": bool(model.region_classifier is not None and config.region_classes.enabled),
        },
        "settings": config.to_dict(),
        "doors_as_edges": bool(doors_as_edges),
    }
