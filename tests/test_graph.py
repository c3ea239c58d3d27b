import io
import json
import math

import networkx as nx
import numpy as np
import pytest

from topomap.errors import LabelError
from topomap.graph import (_border_distance_sq, build_graph, interior_points, read_graphml, to_geojson,
                           to_graphml, to_json)
from topomap.regions import find_regions
from tests.naive_graph import naive_border_distance_sq, naive_edge_length, naive_interior_points, naive_outer_ring

CLASSES = ["room", "corridor", "doorway"]
ROOM, CORR, DOOR = 0, 1, 2
RES = 0.1


def make_to_world(shape, res=RES, origin=(0.0, 0.0, 0.0)):
    """The map_server cell → world formula (DESIGN §1), yaw about the origin."""
    H = shape[0]
    ox, oy, yaw = origin
    cy, sy = math.cos(yaw), math.sin(yaw)

    def to_world(rows, cols):
        u = (np.asarray(cols, float) + 0.5) * res
        v = (H - 1 - np.asarray(rows, float) + 0.5) * res
        return ox + cy * u - sy * v, oy + sy * u + cy * v

    return to_world


def room_door_corridor():
    """Room (left) – doorway (4 cells in the wall) – corridor (right)."""
    lab = np.full((12, 21), -1)
    lab[1:11, 1:10] = ROOM
    lab[4:8, 10] = DOOR
    lab[1:11, 11:20] = CORR
    return lab


def two_rooms_and_corridor():
    lab = np.full((14, 24), -1)
    lab[1:6, 1:23] = CORR
    lab[8:13, 1:11] = ROOM
    lab[8:13, 12:23] = ROOM
    lab[6:8, 4:7] = DOOR
    lab[6:8, 15:19] = DOOR
    lab[7, 12] = ROOM  # the right room touches the corridor through a one-cell gap too
    lab[6, 12] = ROOM
    return lab


def build(lab, *, origin=(0.0, 0.0, 0.0), conf=None, **kw):
    reg = find_regions(lab)
    if conf is None:
        conf = np.where(lab >= 0, 0.75, 0.0)
    G = build_graph(reg, lab, classes=CLASSES, confidence=conf, resolution=RES,
                    to_world=make_to_world(lab.shape, origin=origin), **kw)
    return reg, G


def random_lab(seed, shape=(20, 30)):
    rng = np.random.default_rng(seed)
    lab = rng.integers(0, 3, size=shape)
    lab[rng.random(shape) < 0.2] = -1
    # Blobs rather than salt: upsample a coarse grid.
    return np.kron(lab[: shape[0] // 3, : shape[1] // 3], np.ones((3, 3), int))


def test_nodes_and_attributes_are_plain_and_correct():
    lab = room_door_corridor()
    reg, G = build(lab)
    assert sorted(G.nodes) == list(range(1, reg.n + 1))
    tw = make_to_world(lab.shape)
    for v, d in G.nodes(data=True):
        cells = reg.ids == v
        assert d["label"] == CLASSES[int(reg.label[v - 1])]
        assert d["n_cells"] == cells.sum()
        assert d["area_m2"] == pytest.approx(cells.sum() * RES**2)
        r, c = np.nonzero(cells)
        x, y = tw(r, c)
        assert d["centroid_x"] == pytest.approx(x.mean(), abs=1e-4)
        assert d["centroid_y"] == pytest.approx(y.mean(), abs=1e-4)
        pr, pc = naive_interior_points(reg.ids)[v]
        assert (d["x"], d["y"]) == pytest.approx(tw(pr, pc), abs=1e-4)
        # bbox = extent of the cells' corners (yaw 0)
        assert d["min_x"] == pytest.approx(x.min() - RES / 2)
        assert d["max_x"] == pytest.approx(x.max() + RES / 2)
        assert d["min_y"] == pytest.approx(y.min() - RES / 2)
        assert d["max_y"] == pytest.approx(y.max() + RES / 2)
        assert d["mean_confidence"] == pytest.approx(0.75)
        for val in d.values():
            assert type(val) in (int, float, str, bool, list)
    door = next(v for v, d in G.nodes(data=True) if d["label"] == "doorway")
    assert G.degree[door] == 2
    for u in G.adj[door]:
        e = G.edges[door, u]
        assert e["border_m"] == pytest.approx(4 * RES)  # four shared cell edges
        assert type(e["x"]) is float and type(e["border_m"]) is float


def test_node_areas_sum_to_free_area_and_centroids_with_yaw():
    lab = random_lab(3)
    origin = (1.5, -2.0, 0.4)
    reg, G = build(lab, origin=origin)
    total = sum(d["area_m2"] for _, d in G.nodes(data=True))
    assert total == pytest.approx((lab >= 0).sum() * RES**2, abs=1e-5)
    tw = make_to_world(lab.shape, origin=origin)
    for v, d in G.nodes(data=True):
        r, c = np.nonzero(reg.ids == v)
        x, y = tw(r, c)
        assert (d["centroid_x"], d["centroid_y"]) == pytest.approx((x.mean(), y.mean()), abs=1e-4)
        pr, pc = naive_interior_points(reg.ids)[v]
        assert (d["x"], d["y"]) == pytest.approx(tw(pr, pc), abs=1e-4)
        # bbox contains every cell centre, also when rotated
        assert d["min_x"] <= x.min() + 1e-4 and x.max() - 1e-4 <= d["max_x"]
        assert d["min_y"] <= y.min() + 1e-4 and y.max() - 1e-4 <= d["max_y"]


def test_mean_confidence_is_region_mean():
    lab = room_door_corridor()
    conf = np.random.default_rng(0).random(lab.shape)
    reg, G = build(lab, conf=conf)
    for v, d in G.nodes(data=True):
        assert d["mean_confidence"] == pytest.approx(conf[reg.ids == v].mean(), abs=1e-6)


def shoelace(ring):
    p = np.asarray(ring)
    return 0.5 * np.sum(p[:-1, 0] * p[1:, 1] - p[1:, 0] * p[:-1, 1])


def test_outlines_closed_ccw_inside_bbox():
    lab = random_lab(7)
    _, G = build(lab)
    for _, d in G.nodes(data=True):
        ring = d["outline"]
        assert len(ring) >= 4 and ring[0] == ring[-1]
        assert shoelace(ring) > 0
        assert 0 < shoelace(ring) < 2 * d["max_x"] * d["max_y"]
        xs, ys = [p[0] for p in ring], [p[1] for p in ring]
        assert d["min_x"] - 1e-4 <= min(xs) and max(xs) <= d["max_x"] + 1e-4
        assert d["min_y"] - 1e-4 <= min(ys) and max(ys) <= d["max_y"] + 1e-4


def test_unsimplified_outline_area_matches_filled_region():
    from scipy import ndimage
    lab = random_lab(8)
    reg, G = build(lab, outline_tolerance_m=0.0)
    for v, d in G.nodes(data=True):
        filled = ndimage.binary_fill_holes(reg.ids == v).sum() * RES**2
        # each corner of the cell-edge boundary is cut by a 1/8-cell triangle, in or out
        slack = 0.125 * RES**2 * (len(d["outline"]) - 1)
        assert abs(shoelace(d["outline"]) - filled) <= slack + 1e-9


def test_rectangle_outline_area():
    lab = np.full((12, 12), -1)
    lab[2:10, 3:9] = ROOM  # 8 x 6 cells
    _, G = build(lab)
    (d,) = (d for _, d in G.nodes(data=True))
    # cell-edge rectangle minus four half-cell corner chamfers
    assert shoelace(d["outline"]) == pytest.approx((48 - 4 * 0.125) * RES**2)


def test_doors_as_edges_room_door_corridor():
    lab = room_door_corridor()
    reg, G = build(lab, doors_as_edges=True)
    door_id = int(reg.ids[4, 10])
    labels = sorted(d["label"] for _, d in G.nodes(data=True))
    assert labels == ["corridor", "room"]
    assert G.number_of_edges() == 1
    (u, v, e), = G.edges(data=True)
    tw = make_to_world(lab.shape)
    # the door's point: one cell wide, so every cell ties; the one nearest its centroid (row 5.5),
    # rows 5 and 6 tie again and raster order takes row 5
    assert naive_interior_points(reg.ids)[door_id] == (5, 10)
    dx, dy = tw(5, 10)
    assert e["door"] == door_id and e["doors"] == [door_id]
    assert e["door_width_m"] == pytest.approx(4 * RES)
    assert (e["door_x"], e["door_y"]) == pytest.approx((dx, dy))
    assert e["border_m"] == 0.0
    assert G.graph["doors_as_edges"] is True


def test_doors_as_edges_merges_with_direct_connection_and_keeps_lone_doors():
    lab = two_rooms_and_corridor()
    lab[10, 5] = DOOR  # a doorway inside the left room: one neighbour, stays a node
    reg, G0 = build(lab)
    _, G = build(lab, doors_as_edges=True)
    doors0 = [v for v, d in G0.nodes(data=True) if d["label"] == "doorway"]
    lone = [v for v in doors0 if G0.degree[v] == 1]
    assert len(doors0) == 3 and len(lone) == 1
    assert [v for v, d in G.nodes(data=True) if d["label"] == "doorway"] == lone
    corr = next(v for v, d in G.nodes(data=True) if d["label"] == "corridor")
    rooms = sorted(v for v, d in G.nodes(data=True) if d["label"] == "room")
    assert sorted(G.adj[corr]) == rooms
    right = max(rooms, key=lambda v: G.nodes[v]["x"])
    e = G.edges[corr, right]
    assert e["border_m"] > 0 and "door" in e  # direct contact and a door
    left = min(rooms, key=lambda v: G.nodes[v]["x"])
    assert G.edges[corr, left]["border_m"] == 0.0


def test_doors_as_edges_two_doors_between_one_pair_are_all_kept():
    # room and corridor joined by two doorways: one edge, both doors with their positions
    lab = room_door_corridor()
    lab[4:8, 10] = -1
    lab[2:4, 10] = DOOR      # 2 cells wide
    lab[6:9, 10] = DOOR      # 3 cells wide
    reg, G = build(lab, doors_as_edges=True)
    (u, v, e), = G.edges(data=True)
    top, bottom = int(reg.ids[2, 10]), int(reg.ids[6, 10])
    assert e["doors"] == sorted([top, bottom])
    tw = make_to_world(lab.shape)
    want = {}
    for rid, rows in ((top, [2, 3]), (bottom, [6, 7, 8])):
        x, y = tw(*naive_interior_points(reg.ids)[rid])  # a cell of the door
        assert naive_interior_points(reg.ids)[rid][0] in rows
        want[rid] = (x, y, len(rows) * RES)
    for rid, (x, y), w in zip(e["doors"], e["doors_xy"], e["doors_width_m"]):
        assert (x, y, w) == pytest.approx(want[rid])
    # the edge's own door is the widest one
    assert e["door"] == bottom and e["door_width_m"] == pytest.approx(3 * RES)
    # GraphML keeps the lists as JSON text
    (_, _, e2), = read_graphml(to_graphml(G)).edges(data=True)
    assert json.loads(e2["doors_xy"]) == e["doors_xy"]
    assert json.loads(e2["doors"]) == e["doors"]


def test_graph_attrs_numpy_values_become_plain():
    lab = room_door_corridor()
    _, G = build(lab, graph_attrs={"model_id": "abc", "n": np.int64(3),
                                   "settings": {"t": np.float32(0.5), "v": (1, 2)}})
    assert G.graph["n"] == 3 and type(G.graph["n"]) is int
    assert G.graph["settings"] == {"t": 0.5, "v": [1, 2]}
    assert G.graph["classes"] == CLASSES


def test_graphml_round_trip():
    lab = two_rooms_and_corridor()
    _, G = build(lab, doors_as_edges=True, graph_attrs={"model_id": "m1",
                                                        "settings": {"a": 1}})
    data = to_graphml(G)
    H = read_graphml(data)
    assert sorted(H.nodes) == sorted(G.nodes)
    assert {tuple(sorted(e)) for e in H.edges} == {tuple(sorted(e)) for e in G.edges}

    def decode(v):
        return json.loads(v) if isinstance(v, str) and v[:1] in "[{" else v

    for v in G.nodes:
        assert {k: decode(x) for k, x in H.nodes[v].items()} == G.nodes[v]
        assert type(H.nodes[v]["n_cells"]) is int
    for u, v in G.edges:
        assert {k: decode(x) for k, x in H.edges[u, v].items()} == G.edges[u, v]
    assert {k: decode(x) for k, x in H.graph.items()} == G.graph


def test_json_round_trip():
    lab = two_rooms_and_corridor()
    _, G = build(lab, graph_attrs={"model_id": "m1", "topomap_version": "0.1.0"})
    data = json.loads(to_json(G))
    assert set(data) >= {"nodes", "edges", "graph", "directed", "multigraph"}
    H = nx.node_link_graph(data, edges="edges")
    assert sorted(H.nodes) == sorted(G.nodes)
    for v in G.nodes:
        assert H.nodes[v] == G.nodes[v]
        assert isinstance(H.nodes[v]["outline"], list)
    assert {tuple(sorted(e)) for e in H.edges} == {tuple(sorted(e)) for e in G.edges}
    for u, v in G.edges:
        assert H.edges[u, v] == G.edges[u, v]
    assert H.graph == G.graph
    assert [e["source"] < e["target"] for e in data["edges"]] == [True] * len(data["edges"])


def test_geojson_structure():
    lab = two_rooms_and_corridor()
    _, G = build(lab, graph_attrs={"model_id": "m1"})
    fc = json.loads(to_geojson(G))
    assert fc["type"] == "FeatureCollection"
    nodes = [f for f in fc["features"] if f["geometry"]["type"] == "Point"]
    edges = [f for f in fc["features"] if f["geometry"]["type"] == "MultiLineString"]
    assert len(nodes) + len(edges) == len(fc["features"])
    node_ids = [f["properties"]["id"] for f in nodes]
    assert sorted(node_ids) == sorted(G.nodes)
    all_ids = node_ids + [f["properties"]["id"] for f in edges]
    assert len(set(all_ids)) == len(all_ids)  # Nav2: unique across nodes and edges
    assert len(edges) == 2 * G.number_of_edges()  # both directions
    directed = set()
    for f in edges:
        p = f["properties"]
        assert p["startid"] in node_ids and p["endid"] in node_ids
        directed.add((p["startid"], p["endid"]))
        line = f["geometry"]["coordinates"][0]
        s, t = G.nodes[p["startid"]], G.nodes[p["endid"]]
        assert line[0] == [s["x"], s["y"]] and line[-1] == [t["x"], t["y"]]
        assert "border_m" in p["metadata"]
    assert directed == {(u, v) for u, v in G.edges} | {(v, u) for u, v in G.edges}
    for f in nodes:
        p = f["properties"]
        d = G.nodes[p["id"]]
        assert p["frame"] == "map"
        assert f["geometry"]["coordinates"] == [d["x"], d["y"]]
        meta = p["metadata"]
        assert meta["label"] == d["label"] and meta["area_m2"] == d["area_m2"]
        region = meta["region"]
        assert [[x, y] for x, y in zip(region["x_values"], region["y_values"])] == d["outline"]

        def scalars_only(m):  # what nav2's loader accepts
            for val in m.values():
                if isinstance(val, dict):
                    scalars_only(val)
                elif isinstance(val, list):
                    assert all(isinstance(x, (int, float, str, bool)) for x in val)
                else:
                    assert isinstance(val, (int, float, str, bool))

        scalars_only(meta)


def read_nav2_route_geojson(data: bytes):
    """The graph as nav2_route's GeoJsonGraphFileLoader reads it (written from its documented
    behaviour): Point features are nodes (``properties.id``, ``geometry.coordinates[0:2]``,
    optional ``frame``), MultiLineString/LineString features are directed edges (``id``,
    ``startid``, ``endid`` required; ``cost`` default 0, ``overridable`` default true); metadata
    values are scalars, arrays of scalars or nested objects; ids are unsigned and unique across
    nodes and edges; an edge whose start or end id is no node is an error; without
    overridable, or with no scorer, the cost must be > 0."""
    fc = json.loads(data)
    nodes, edges = {}, []
    seen = set()

    def check_meta(m):
        for val in m.values():
            if isinstance(val, dict):
                check_meta(val)
            elif isinstance(val, list):
                assert all(isinstance(x, (int, float, str, bool)) for x in val)
            else:
                assert isinstance(val, (int, float, str, bool))

    for f in fc["features"]:
        p = f["properties"]
        kind = f["geometry"]["type"]
        if kind not in ("Point", "MultiLineString", "LineString"):
            continue
        fid = p["id"]
        assert isinstance(fid, int) and fid >= 0 and fid not in seen
        seen.add(fid)
        check_meta(p.get("metadata", {}))
        if kind == "Point":
            x, y = f["geometry"]["coordinates"][:2]
            nodes[fid] = (float(x), float(y), p.get("frame", ""))
        else:
            edges.append((fid, p["startid"], p["endid"], float(p.get("cost", 0.0)),
                          bool(p.get("overridable", True))))
    for fid, s, t, cost, over in edges:
        assert s in nodes and t in nodes, f"edge {fid}: start or end id is no node"
        if not over:
            assert cost > 0, f"edge {fid} has no valid cost"
    return nodes, edges


@pytest.mark.parametrize("doors_as_edges", [False, True])
def test_geojson_reads_as_nav2_route_reads_it(doors_as_edges):
    lab = two_rooms_and_corridor()
    _, G = build(lab, doors_as_edges=doors_as_edges)
    nodes, edges = read_nav2_route_geojson(to_geojson(G))
    assert set(nodes) == set(G.nodes)
    for v, (x, y, frame) in nodes.items():
        assert (x, y, frame) == (G.nodes[v]["x"], G.nodes[v]["y"], "map")
    # one feature per direction, each with the edge's path length as its cost, not overridable
    got = {(s, t): (cost, over) for _, s, t, cost, over in edges}
    assert len(got) == len(edges) == 2 * G.number_of_edges()
    for u, v, e in G.edges(data=True):
        assert got[(u, v)] == got[(v, u)] == (e["length_m"], False)
    # edge ids follow the node ids without clashing
    assert min(fid for fid, *_ in edges) > max(nodes)


def test_writers_are_deterministic():
    lab = random_lab(11)
    outs = []
    for _ in range(2):
        _, G = build(lab.copy(), doors_as_edges=True, graph_attrs={"k": [1, 2]})
        outs.append((to_graphml(G), to_json(G), to_geojson(G)))
    assert outs[0] == outs[1]
    # Insertion order of the graph must not matter either.
    _, G = build(lab)
    H = nx.Graph()
    H.graph.update(G.graph)
    for v in reversed(list(G.nodes)):
        H.add_node(v, **dict(reversed(list(G.nodes[v].items()))))
    for u, v in reversed(list(G.edges)):
        H.add_edge(v, u, **G.edges[u, v])
    assert to_json(H) == to_json(G)
    assert to_graphml(H) == to_graphml(G)
    assert to_geojson(H) == to_geojson(G)


def test_graphml_readable_by_plain_networkx():
    _, G = build(room_door_corridor())
    H = nx.read_graphml(io.BytesIO(to_graphml(G)))
    assert H.number_of_nodes() == G.number_of_nodes()


def test_build_graph_rejects_mismatched_input():
    lab = room_door_corridor()
    reg = find_regions(lab)
    tw = make_to_world(lab.shape)
    with pytest.raises(LabelError, match="same shape"):
        build_graph(reg, lab, classes=CLASSES, confidence=np.ones((2, 2)), resolution=RES,
                    to_world=tw)
    other = lab.copy()
    other[0, 0] = ROOM
    with pytest.raises(LabelError, match="free cells"):
        build_graph(reg, other, classes=CLASSES, confidence=np.ones(lab.shape),
                    resolution=RES, to_world=tw)
    with pytest.raises(LabelError, match="outside"):
        build_graph(reg, lab, classes=CLASSES[:2], confidence=np.ones(lab.shape),
                    resolution=RES, to_world=tw)


def test_empty_map_gives_empty_graph():
    lab = np.full((4, 4), -1)
    _, G = build(lab)
    assert G.number_of_nodes() == 0
    assert json.loads(to_geojson(G))["features"] == []
    assert json.loads(to_json(G))["nodes"] == []
    assert read_graphml(to_graphml(G)).number_of_nodes() == 0


@pytest.mark.parametrize("seed", range(8))
def test_outer_ring_equals_skimage_find_contours(seed):
    """Every region of random rasters (holes, diagonal-only cells, several pieces of one id,
    the map border) gets scikit-image's outer contour, point for point."""
    from topomap.graph import _outer_ring

    rng = np.random.default_rng(seed)
    for _ in range(6):
        h, w = (int(v) for v in rng.integers(1, 40, size=2))
        n = int(rng.integers(1, 5))
        ids = np.where(rng.random((h, w)) < rng.uniform(0.2, 0.9), rng.integers(1, n + 1, size=(h, w)), 0)
        if seed == 0:
            ids[:] = 1  # one region covering the box
        ids = ids.astype(np.int32)
        for rid in range(1, n + 1):
            rr, cc = np.nonzero(ids == rid)
            if not len(rr):
                continue
            r0, r1, c0, c1 = rr.min(), rr.max() + 1, cc.min(), cc.max() + 1
            got = _outer_ring(ids, rid, r0, r1, c0, c1)
            ref = naive_outer_ring(ids[r0:r1, c0:c1] == rid)
            assert got.dtype == ref.dtype and got.tobytes() == ref.tobytes()


def test_outer_ring_ties_go_to_the_contour_skimage_lists_first():
    """Pieces of one id whose outlines tie in area and length: the first in scikit-image's
    order wins, which depends on which of two joined contours keeps its number."""
    from topomap.graph import _outer_ring

    ids = np.array([[1, 1, 0, 0, 0, 1, 0, 1, 0, 1],
                    [1, 0, 0, 1, 1, 0, 0, 0, 1, 0],
                    [0, 0, 1, 0, 1, 0, 0, 0, 1, 1]], dtype=np.int32)
    got = _outer_ring(ids, 1, 0, 3, 0, 10)
    assert got.tobytes() == naive_outer_ring(ids == 1).tobytes()


def _random_rings(rng, n):
    """Outer contours of random blobs (skimage.find_contours, as build_graph takes them)
    plus random closed walks on the half-cell lattice and a few tiny chains."""
    from skimage.measure import find_contours

    rings = []
    for _ in range(n):
        h, w = rng.integers(2, 30, size=2)
        mask = np.pad(rng.random((h, w)) < rng.uniform(0.4, 0.95), 1).astype(float)
        rings += find_contours(mask, 0.5, fully_connected="high")
        steps = rng.integers(-2, 3, size=(int(rng.integers(2, 60)), 2)) * 0.5
        walk = np.cumsum(steps, axis=0)
        rings.append(np.vstack([walk, walk[:1]]))
    rings += [np.array([[1.0, 2.0]]), np.array([[0.0, 0.0], [0.5, 1.0]]), np.array([[0.0, 0.0], [3.0, 0.5], [0.0, 0.0]])]
    return rings


@pytest.mark.parametrize("tol", [0.0, 0.3, 0.5, 1.0, 2.5])
def test_batched_douglas_peucker_equals_skimage(tol):
    from skimage.measure import approximate_polygon

    from topomap.graph import _approximate_polygons

    rings = _random_rings(np.random.default_rng(int(10 * tol)), 60)
    got = _approximate_polygons(rings, tol)
    assert len(got) == len(rings)
    for ring, g in zip(rings, got):
        ref = approximate_polygon(ring, tolerance=tol)
        assert g.shape == ref.shape and g.tobytes() == ref.tobytes()  # the very same floats
    assert _approximate_polygons([], tol) == []


def test_region_sums_equal_bincount_and_find_objects():
    from scipy import ndimage

    from topomap.graph import _region_sums

    rng = np.random.default_rng(7)
    lab = rng.integers(0, 3, size=(23, 31))
    lab[rng.random(lab.shape) < 0.3] = -1
    reg = find_regions(lab)
    conf = rng.random(lab.shape)
    sr, sc, sf, box = _region_sums(reg.ids, conf, reg.n)
    rows, cols = np.indices(lab.shape)
    flat = reg.ids.ravel()
    for got, w in ((sr, rows), (sc, cols), (sf, conf)):
        ref = np.bincount(flat, weights=w.ravel(), minlength=reg.n + 1)[1:]
        assert got.tobytes() == ref.tobytes()
    slices = ndimage.find_objects(reg.ids, max_label=reg.n)
    assert box.tolist() == [[a.start, a.stop, b.start, b.stop] for a, b in slices]


# --------------------------------------------------------------------------- node points


@pytest.mark.parametrize("seed", range(12))
def test_border_distance_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    H, W = rng.integers(1, 26, size=2)
    lab = rng.integers(-1, 3, size=(H, W))
    if seed % 2:  # blobs as well as salt
        lab = np.kron(lab[: max(1, H // 3), : max(1, W // 3)], np.ones((3, 3), int))
    ids = find_regions(lab).ids
    got = _border_distance_sq(np.ascontiguousarray(ids, dtype=np.int32))
    np.testing.assert_array_equal(got, naive_border_distance_sq(ids))


@pytest.mark.parametrize("seed", range(8))
def test_interior_points_equal_brute_force_and_lie_in_their_region(seed):
    lab = random_lab(seed, shape=(24, 36))
    reg = find_regions(lab)
    r, c = np.nonzero(reg.ids > 0)
    n = reg.n
    mean_r = np.bincount(reg.ids[r, c] - 1, weights=r, minlength=n) / reg.n_cells
    mean_c = np.bincount(reg.ids[r, c] - 1, weights=c, minlength=n) / reg.n_cells
    got = interior_points(reg.ids, mean_r, mean_c)
    want = naive_interior_points(reg.ids)
    for i in range(n):
        assert tuple(got[i]) == want[i + 1]
        assert reg.ids[got[i][0], got[i][1]] == i + 1


def test_l_shaped_corridor_node_lies_inside_although_its_centroid_does_not():
    lab = np.full((30, 30), -1)
    lab[2:6, 2:28] = CORR    # top arm, 4 cells wide
    lab[2:28, 2:6] = CORR    # left arm
    lab[10:26, 10:26] = ROOM  # a room in the elbow, not touching the corridor
    reg, G = build(lab)
    tw = make_to_world(lab.shape)
    corr = next(v for v, d in G.nodes(data=True) if d["label"] == "corridor")
    d = G.nodes[corr]
    # the centroid is in the room's wall gap / room, not on the corridor
    to_cell = lambda x, y: (int(round(lab.shape[0] - 1 - (y / RES - 0.5))), int(round(x / RES - 0.5)))  # noqa: E731
    cr, cc = to_cell(d["centroid_x"], d["centroid_y"])
    assert reg.ids[cr, cc] != corr
    pr, pc = to_cell(d["x"], d["y"])
    assert reg.ids[pr, pc] == corr
    # every arm cell two cells from both long walls ties (distance 2); the one nearest the centroid wins
    assert (pr, pc) == naive_interior_points(reg.ids)[corr]
    assert (d["x"], d["y"]) == pytest.approx(tw(pr, pc))


def test_every_node_lies_on_a_cell_of_its_own_region_with_doors_as_edges():
    lab = two_rooms_and_corridor()
    reg, G = build(lab, doors_as_edges=True)
    H = lab.shape[0]
    for v, d in G.nodes(data=True):
        r = int(round(H - 1 - (d["y"] / RES - 0.5)))
        c = int(round(d["x"] / RES - 0.5))
        assert reg.ids[r, c] == v


# --------------------------------------------------------------------------- edge lengths


def two_rooms_one_door():
    """Rooms 9 x 9 (points at their centres (5, 5) and (5, 15)), a 3-cell door at column 10."""
    lab = np.full((11, 21), -1)
    lab[1:10, 1:10] = ROOM
    lab[4:7, 10] = DOOR
    lab[1:10, 11:20] = ROOM
    return lab


def test_edge_length_through_the_door_on_a_hand_made_map():
    lab = two_rooms_one_door()
    reg, G = build(lab, doors_as_edges=True)
    (u, v, e), = G.edges(data=True)
    # room points (5, 5) and (5, 15), door point (5, 10): 5 + 5 cells of 0.1 m
    assert e["length_m"] == pytest.approx(1.0, abs=1e-9) and e["doors_length_m"] == [e["length_m"]]
    # without doors as edges: room point → its cell (5, 9) at the contact (5, 9.5), one step to
    # the door's cell (5, 10), which is the door's point: 4 + 1 + 0 cells
    _, G0 = build(lab)
    assert sorted(e["length_m"] for *_, e in G0.edges(data=True)) == pytest.approx([0.5, 0.5])


def test_edge_length_follows_the_corridor_round_its_corner():
    # A room below the end of an L corridor: the straight node→door→node line would cross the
    # wall between the arms; the path goes round the elbow.
    lab = np.full((24, 24), -1)
    lab[1:4, 1:23] = CORR    # top arm, 3 wide: point on the middle row 2
    lab[1:23, 1:4] = CORR    # left arm
    lab[20:23, 6:12] = ROOM
    lab[21, 4:6] = DOOR      # door from the left arm's foot to the room
    reg, G = build(lab, doors_as_edges=True)
    (u, v, e), = G.edges(data=True)
    pts = {w: (int(round(lab.shape[0] - 1 - (d["y"] / RES - 0.5))), int(round(d["x"] / RES - 0.5)))
           for w, d in G.nodes(data=True)}
    door = e["door"]
    want = naive_edge_length(reg.ids, {**pts, door: naive_interior_points(reg.ids)[door]}, G, u, v)
    assert e["length_m"] == pytest.approx(want * RES)
    du = math.dist((G.nodes[u]["x"], G.nodes[u]["y"]), (e["door_x"], e["door_y"]))
    dv = math.dist((G.nodes[v]["x"], G.nodes[v]["y"]), (e["door_x"], e["door_y"]))
    assert e["length_m"] > du + dv + 0.2  # well longer than the straight legs


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("doors_as_edges", [False, True])
def test_edge_lengths_equal_scipy_dijkstra(seed, doors_as_edges):
    lab = random_lab(seed, shape=(21, 30))
    reg, G = build(lab, doors_as_edges=doors_as_edges)
    pts = naive_interior_points(reg.ids)
    contact = {tuple(p): rc for p, rc in zip(reg.pairs.tolist(), reg.contact_rc.tolist())}
    for u, v, e in G.edges(data=True):
        want = naive_edge_length(reg.ids, pts, G, u, v, contact.get((min(u, v), max(u, v))))
        assert e["length_m"] == pytest.approx(want * RES, abs=1e-6), (u, v)
        # never shorter than the straight legs through each door's point
        a, b = (G.nodes[u]["x"], G.nodes[u]["y"]), (G.nodes[v]["x"], G.nodes[v]["y"])
        for p, length in zip(e.get("doors_xy", ()), e.get("doors_length_m", ())):
            assert length >= math.dist(a, p) + math.dist(p, b) - 1e-6
        if "doors" in e:
            assert e["length_m"] == min(e["doors_length_m"])


def test_rounding_coordinates_at_once_equals_round_one_by_one():
    # _rc_array must give round(x, 4) + 0.0 bit for bit: random values, exact binary ties
    # (k / 32: x 10^4 a half-integer), values next to decimal ties, signed zeros, huge and
    # tiny values, inf and nan (which go through round itself).
    from topomap.graph import _rc, _rc_array

    rng = np.random.default_rng(1)
    ties = (np.arange(-5000, 5000) + 0.5) / 1e4
    vals = np.concatenate([rng.uniform(-1000, 1000, 20000), rng.uniform(-1e8, 1e8, 2000), np.arange(-3200, 3200) / 32.0,
                           ties, np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf),
                           [0.0, -0.0, 1e300, -1e300, 2.0**52, 2.0**53 + 2, 1e-320, -1e-320, -0.00005, -0.00004999]])
    want = np.array([_rc(v) for v in vals.tolist()])
    got = _rc_array(vals.reshape(-1, 2))
    assert got.shape == (vals.size // 2, 2)
    assert got.reshape(-1).tobytes() == want.tobytes()
    odd = _rc_array(np.array([np.inf, -np.inf, np.nan]))
    assert odd[0] == _rc(np.inf) == np.inf and odd[1] == -np.inf and np.isnan(odd[2]) and np.isnan(_rc(np.nan))
