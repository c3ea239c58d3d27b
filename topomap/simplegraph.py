"""A small undirected graph with networkx's interface, for the command line's builds.

``topomap build`` writes a graph file and never hands the graph to anyone, so it has no use for
networkx itself, whose import is ~285 modules (0.11-0.20 s of every command, load 1-3). The
command builds its graph as a :class:`Graph` instead (``graph_class`` of
:func:`topomap.graph.build_graph`); the library's :func:`topomap.build` keeps returning a
``networkx.Graph``. :class:`Graph` has the part of ``networkx.Graph``'s interface that topomap's
graph stage, writers and pictures use, with the same semantics: nodes and each node's
neighbours in insertion order, one attribute dict per edge shared by both ends, and edges
iterated as networkx does (every node in order, its neighbours in order, each edge once), so
that the writers give the same bytes for either (tests/test_simplegraph.py builds both side by
side and compares every output).
"""

from __future__ import annotations

from typing import Any, Hashable, Iterator


class _OverNodes:
    """Iterate, ``len`` and ``in`` over the nodes of ``self._node`` (node → attributes), in
    insertion order: for the graph and its ``nodes`` view alike."""

    __slots__ = ()
    _node: dict

    def __iter__(self) -> Iterator:
        return iter(self._node)

    def __len__(self) -> int:
        return len(self._node)

    def __contains__(self, n) -> bool:
        return n in self._node


class _NodeView(_OverNodes):
    """``G.nodes``: iterate, ``len``, ``in``, ``G.nodes[n]`` (the attribute dict),
    ``G.nodes(data=True)`` ((node, attributes) pairs)."""

    __slots__ = ("_node",)

    def __init__(self, node: dict) -> None:
        self._node = node

    def __getitem__(self, n) -> dict:
        return self._node[n]

    def __call__(self, data: bool = False):
        return iter(self._node.items()) if data else iter(self._node)


class _EdgeView:
    """``G.edges``: iterate (u, v), ``len``, ``G.edges[u, v]`` (the attribute dict),
    ``G.edges(data=True)`` ((u, v, attributes) triples)."""

    __slots__ = ("_adj",)

    def __init__(self, adj: dict) -> None:
        self._adj = adj

    def _triples(self) -> Iterator[tuple]:
        seen = set()
        for n, nbrs in self._adj.items():
            for nbr, d in nbrs.items():
                if nbr not in seen:
                    yield n, nbr, d
            seen.add(n)

    def __iter__(self) -> Iterator[tuple]:
        return ((u, v) for u, v, _ in self._triples())

    def __len__(self) -> int:
        return sum(1 for _ in self._triples())

    def __getitem__(self, e) -> dict:
        u, v = e
        return self._adj[u][v]

    def __call__(self, data: bool = False):
        return self._triples() if data else iter(self)


class _DegreeView:
    """``G.degree[n]``: the number of edges at ``n`` (a self-loop counts twice)."""

    __slots__ = ("_adj",)

    def __init__(self, adj: dict) -> None:
        self._adj = adj

    def __getitem__(self, n) -> int:
        nbrs = self._adj[n]
        return len(nbrs) + (n in nbrs)


class Graph(_OverNodes):
    """An undirected graph: ``graph`` (its attributes), ``nodes``, ``edges``, ``adj``,
    ``degree``, ``add_node``, ``add_edge``, ``has_edge``, ``remove_node``,
    ``number_of_nodes``, ``number_of_edges``, as in ``networkx.Graph``."""

    def __init__(self) -> None:
        self.graph: dict[str, Any] = {}
        self._node: dict[Hashable, dict] = {}
        self._adj: dict[Hashable, dict[Hashable, dict]] = {}

    @property
    def nodes(self) -> _NodeView:
        return _NodeView(self._node)

    @property
    def edges(self) -> _EdgeView:
        return _EdgeView(self._adj)

    @property
    def adj(self) -> dict:
        return self._adj

    @property
    def degree(self) -> _DegreeView:
        return _DegreeView(self._adj)

    def is_directed(self) -> bool:
        return False

    def is_multigraph(self) -> bool:
        return False

    def add_node(self, node_for_adding, **attr) -> None:
        n = node_for_adding
        if n not in self._node:
            self._adj[n] = {}
            self._node[n] = attr
        else:
            self._node[n].update(attr)

    def add_edge(self, u_of_edge, v_of_edge, **attr) -> None:
        u, v = u_of_edge, v_of_edge
        for n in (u, v):
            if n not in self._node:
                self._adj[n] = {}
                self._node[n] = {}
        d = self._adj[u].get(v, {})
        d.update(attr)
        self._adj[u][v] = d
        self._adj[v][u] = d

    def has_edge(self, u, v) -> bool:
        return u in self._adj and v in self._adj[u]

    def remove_node(self, n) -> None:
        nbrs = self._adj.pop(n)  # KeyError for a missing node, as networkx's NetworkXError
        del self._node[n]
        for u in nbrs:
            if u != n:
                del self._adj[u][n]

    def number_of_nodes(self) -> int:
        return len(self._node)

    def number_of_edges(self) -> int:
        return sum(len(nbrs) + (n in nbrs) for n, nbrs in self._adj.items()) // 2
