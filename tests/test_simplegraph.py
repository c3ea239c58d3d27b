"""topomap.simplegraph.Graph against networkx.Graph, and the writers against networkx's own."""

import random

import networkx as nx
import pytest

from topomap import graph as tg
from topomap.simplegraph import Graph


def _random_ops(rng: random.Random, n_ops: int):
    values = [True, False, 0, -3, 7, 2.5, -0.125, 1e-7, 3.0, "", "room", "a<b & 'c' \"d\"", "ü → ✓"]
    ops = []
    for _ in range(n_ops):
        r = rng.random()
        attrs = {rng.choice(["label", "x", "y", "n", "flag", "w"]): rng.choice(values)
                 for _ in range(rng.randrange(4))}
        if r < 0.3:
            ops.append(("add_node", rng.randrange(12), attrs))
        elif r < 0.85:
            ops.append(("add_edge", (rng.randrange(12), rng.randrange(12)), attrs))
        else:
            ops.append(("remove_node", rng.randrange(12), {}))
    return ops


def _apply(G, ops):
    for op, arg, attrs in ops:
        if op == "add_node":
            G.add_node(arg, **attrs)
        elif op == "add_edge":
            G.add_edge(*arg, **attrs)
        elif arg in G:
            G.remove_node(arg)
    return G


@pytest.mark.parametrize("seed", range(40))
def test_same_graph_as_networkx(seed):
    rng = random.Random(seed)
    ops = _random_ops(rng, rng.randrange(1, 60))
    G, N = _apply(Graph(), ops), _apply(nx.Graph(), ops)
    assert list(G.nodes) == list(N.nodes) and list(G) == list(N) and len(G) == len(N) == len(G.nodes)
    assert list(G.nodes(data=True)) == list(N.nodes(data=True))
    assert list(G.edges) == list(N.edges) and len(G.edges) == len(N.edges)
    assert list(G.edges(data=True)) == list(N.edges(data=True))
    assert G.number_of_nodes() == N.number_of_nodes() and G.number_of_edges() == N.number_of_edges()
    for u in N:
        assert G.nodes[u] == N.nodes[u] and G.degree[u] == N.degree[u]
        assert list(G.adj[u]) == list(N.adj[u])
        for v in range(12):
            assert G.has_edge(u, v) == N.has_edge(u, v)
            if N.has_edge(u, v):
                assert G.edges[u, v] == N.edges[u, v] and G.edges[u, v] is G.edges[v, u]
    assert not G.is_directed() and not G.is_multigraph()


@pytest.mark.parametrize("seed", range(40))
def test_writers_give_networkx_bytes(seed):
    rng = random.Random(seed)
    ops = _random_ops(rng, rng.randrange(0, 60))
    G, N = _apply(Graph(), ops), _apply(nx.Graph(), ops)
    attrs = {"classes": ["corridor", "room"], "resolution_m": 0.05, "doors_as_edges": bool(seed % 2),
             "name": "map & <plan>"}
    if seed % 3 == 0:
        attrs["id"] = f"g{seed}"
    G.graph.update(attrs)
    N.graph.update(attrs)
    H = tg._canonical(N, scalar_only=True)
    assert tg._graphml_lines(H) == list(nx.generate_graphml(H, encoding="utf-8", prettyprint=True))
    H = tg._canonical(N, scalar_only=False)
    assert tg._node_link_data(H) == nx.node_link_data(H, edges="edges")
    for write in (tg.to_graphml, tg.to_json):
        assert write(G) == write(N)
    assert tg.read_graphml(tg.to_graphml(G)).number_of_edges() == N.number_of_edges()


def test_graphml_defaults_of_networkx():
    # node_default / edge_default graph attributes become the keys' <default> (networkx's rule).
    N = nx.Graph()
    N.graph.update({"node_default": {"label": "room"}, "edge_default": {}, "x": 1})
    N.add_node(1, label="corridor")
    N.add_edge(1, 2, w=0.5)
    H = tg._canonical(N, scalar_only=False)
    H.graph["node_default"] = {"label": "room"}
    H.graph["edge_default"] = {}
    assert tg._graphml_lines(H) == list(nx.generate_graphml(H, encoding="utf-8", prettyprint=True))
    assert "<default>room</default>" in "\n".join(tg._graphml_lines(H))


def test_a_build_writes_the_same_bytes_with_either_graph(building_dir, tiny_model_path):
    from topomap import api
    from topomap.config import load_config

    grid = api.load_map(building_dir / "synth_000.yaml")
    model = api.load_model(tiny_model_path)
    cfg = load_config(None)
    for doors in (False, True):
        a = api.build_loaded(grid, model, cfg, doors_as_edges=doors)
        b = api.build_loaded(grid, model, cfg, doors_as_edges=doors, graph_class=Graph)
        assert isinstance(a.graph, nx.Graph) and isinstance(b.graph, Graph)
        assert b.graph.number_of_edges() == a.graph.number_of_edges() and b.counts() == a.counts()
        for fmt in ("graphml", "json", "geojson", "segments", "overlay"):
            assert a.encode(fmt) == b.encode(fmt), fmt
