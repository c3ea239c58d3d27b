"""Training, the model file, and the build pipeline end to end on a small synthetic building."""

from __future__ import annotations

import json

import numpy as np
import pytest

from topomap.cli import main
from topomap.config import load_config
from topomap.errors import ModelError
from topomap.grid import load_map
from topomap.model import load_model, model_from_dict


def test_model_round_trip_is_exact(tiny_model_path, tmp_path):
    m = load_model(tiny_model_path)
    again = tmp_path / "again.json"
    again.write_bytes(m.to_bytes())
    assert again.read_bytes() == tiny_model_path.read_bytes()
    m2 = load_model(again)
    X = np.random.default_rng(0).normal(size=(50, len(m.features.names))).astype(np.float32)
    np.testing.assert_array_equal(m.histogram(X), m2.histogram(X))


def test_model_contents(tiny_model_path):
    m = load_model(tiny_model_path)
    assert m.classes == ("room", "corridor", "doorway")
    assert m.labels == ("room", "corridor", "doorway", "wall")
    np.testing.assert_allclose(m.zbar.sum(axis=1), 1.0)
    np.testing.assert_allclose(m.move.sum(axis=1), 1.0)
    assert np.all(m.move > 0)
    assert m.p_label.shape == (4,) and m.p_cond.shape == (4, 4)
    # z̄(l) of each class puts most weight on that class for a sane classifier.
    assert np.all(np.argmax(m.zbar, axis=1) == np.arange(3))
    prov = m.provenance
    assert prov["seed"] == 0 and len(prov["maps"]) == 2
    assert sum(prov["samples"].values()) <= 3000


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(schema_version=99), r"schema version 99, this topomap reads version 1"),
        (lambda d: d.pop("hmm"), r"missing field hmm"),
        (lambda d: d["hmm"].update(move=[[1.0]]), r"hmm.move has shape \(1, 1\), expected \(3, 3\)"),
        (lambda d: d["label_statistics"].update(labels=["a"]), r"classes followed by wall"),
        (lambda d: d.update(format="other"), r"not a topomap model file"),
        (lambda d: d["settings"]["scan"].pop("n_beams"), r"missing field settings.scan.n_beams"),
        (lambda d: d.update(classes=["room", "room"]), r"at least two distinct names"),
    ],
)
def test_tampered_model_fails_cleanly(tiny_model_path, edit, message):
    d = json.loads(tiny_model_path.read_text())
    edit(d)
    with pytest.raises(ModelError, match=message):
        model_from_dict(d, where="m.json")


def test_model_refuses_other_scan_settings(tiny_model_path, building_dir):
    from topomap.pipeline import build

    m = load_model(tiny_model_path)
    grid = load_map(building_dir / "synth_000.yaml")
    with pytest.raises(ModelError, match=r"m.json: trained with scans of 360 beams"):
        build(grid, m, load_config(None, ["scan.n_beams=180"]), model_name="m.json")
    with pytest.raises(ModelError, match=r"gap_thresholds_m"):
        build(grid, m, load_config(None, ["features.gap_thresholds_m=[1.0]"]), model_name="m.json")


@pytest.fixture(scope="module")
def built(tiny_model_path, building_dir):
    from topomap.pipeline import build

    grid = load_map(building_dir / "synth_000.yaml")
    return grid, build(grid, load_model(tiny_model_path), load_config())


def test_build_result_is_consistent(built):
    grid, r = built
    free = grid.free
    for lab in (r.raw_labels, r.relaxed_labels, r.labels):
        assert np.array_equal(lab >= 0, free)
    np.testing.assert_allclose(r.z[free].sum(axis=1), 1.0, atol=1e-5)
    G = r.graph
    ids = r.regions.ids
    assert G.number_of_nodes() == ids.max()
    assert set(G.nodes) == set(range(1, ids.max() + 1))
    for n, d in G.nodes(data=True):
        assert d["n_cells"] == int((ids == n).sum())
    assert sum(d["area_m2"] for _, d in G.nodes(data=True)) == pytest.approx(grid.free_area_m2, rel=1e-6)
    assert G.graph["map"]["resolution"] == grid.resolution


def test_relaxation_and_correction_agree_with_truth_more(built, building_dir):
    """On the building the model was trained on, smoothing must not lose accuracy."""
    from topomap.evaluate import label_rates
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map

    _, r = built
    truth = read_labelled_map(building_dir / "synth_000_labels.png", load_legend(None)).labels
    raw = label_rates(r.raw_labels, truth, n_classes=3).rate
    final = label_rates(r.labels, truth, n_classes=3).rate
    assert final >= raw - 0.01
    assert final > 0.7


@pytest.mark.parametrize("extra", [[], ["--doors-as-edges", "--segments"]])
def test_a_build_imports_neither_scipy_special_nor_ndimage_nor_linalg(tiny_model_path, building_dir, tmp_path, extra):
    # scipy.special + scipy.ndimage cost ~0.35 s at every start of a build process, and
    # scipy.linalg (numba's BLAS probe, skipped by topomap._jit) ~0.2 s; --doors-as-edges finds
    # the nearest node of a doorway cell with topomap's own copy of ndimage's transform; and
    # numba's threading layer (multiprocessing) stays unlaunched (topomap._jit.num_threads); and
    # the command's graph is a topomap.simplegraph.Graph (networkx: ~285 modules).
    import subprocess
    import sys

    more = [str(tmp_path / "s.png") if x == "--segments" else None for x in extra]
    args = [a for x, m in zip(extra, more) for a in ([x, m] if m else [x])]
    code = (
        "import sys\n"
        "from topomap.cli import main\n"
        f"rc = main(['build', {str(building_dir / 'synth_000.yaml')!r}, '--model', {str(tiny_model_path)!r},"
        f" '-o', {str(tmp_path / 'g.json')!r}, '--overlay', {str(tmp_path / 'o.png')!r}, '-q', *{args!r}])\n"
        "assert rc == 0, rc\n"
        "print(sorted(m for m in sys.modules if m.startswith(('scipy.special', 'scipy.ndimage', 'scipy.linalg',\n"
        "                                                     'multiprocessing', 'networkx'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_a_warm_build_loads_its_kernels_without_numbas_registries(tiny_model_path, building_dir, tmp_path):
    # topomap._jit: loading a cached kernel skips numba's context refresh (its random, typed
    # containers, polynomial, ... registries, ~0.3-0.5 s of every warm command) and numba's
    # numpy implementations (arraymath, linalg: imported at the first compile); compiling
    # afterwards still works (numba's compiler refreshes the contexts itself), without the
    # BLAS probe's scipy.linalg.
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from topomap.cli import main\n"
        f"rc = main(['build', {str(building_dir / 'synth_000.yaml')!r}, '--model', {str(tiny_model_path)!r},"
        f" '-o', {str(tmp_path / 'g.json')!r}, '-q', '--overwrite', '--doors-as-edges'])\n"
        "assert rc == 0, rc\n"
        "from topomap import lattice, raycast\n"
        "hits = sum(sum(k.stats.cache_hits.values()) for k in (raycast._cast_rays, lattice._fill_level))\n"
        "reg = sorted(m for m in ('numba.typed.dictimpl', 'numba.np.random.generator_methods', 'numba.np.arraymath',\n"
        "                         'numba.np.linalg') if m in sys.modules)\n"
        "from numba import njit\n"
        "@njit\n"
        "def f(n):\n"
        "    d = {}\n"
        "    for i in range(n):\n"
        "        d[i] = i * 0.5\n"
        "    return len(d), d[n - 1]\n"
        "print(hits, reg, f(5), 'numba.np.arraymath' in sys.modules, 'scipy.linalg' in sys.modules)\n"
    )
    outs = []
    for _ in range(2):  # the first may compile (a cold cache); the second loads from the cache
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        outs.append(out.stdout.strip().splitlines()[-1])
    assert outs[1] == "2 [] (5, 2.0) True False"


def test_build_is_deterministic_across_threads(tiny_model_path, building_dir, tmp_path, capsys):
    import numba

    outs = []
    before = numba.get_num_threads()
    try:
        for i, threads in enumerate((1, 2 if numba.config.NUMBA_NUM_THREADS >= 2 else 1)):
            numba.set_num_threads(threads)
            d = tmp_path / f"run{i}"
            d.mkdir()
            code = main(["build", str(building_dir / "synth_000.yaml"), "--model", str(tiny_model_path),
                         "-o", str(d / "g.json"), "--segments", str(d / "s.png"), "--overlay", str(d / "o.png"),
                         "--labels", str(d / "l.png"), "-q"])
            assert code == 0, capsys.readouterr().err
            outs.append({p.name: p.read_bytes() for p in d.iterdir()})
    finally:
        numba.set_num_threads(before)
    assert outs[0] == outs[1]
    assert set(outs[0]) == {"g.json", "s.png", "o.png", "l.png"}


def test_build_cli_formats_overwrite_and_stdout(tiny_model_path, building_dir, tmp_path, capsys):
    import networkx as nx

    from topomap.graph import read_graphml

    m = str(building_dir / "synth_000.yaml")
    out = tmp_path / "g.graphml"
    assert main(["build", m, "--model", str(tiny_model_path), "-o", str(out), "-q"]) == 0
    G = read_graphml(out.read_bytes())
    assert G.number_of_nodes() > 0
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["build", m, "--model", str(tiny_model_path), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "exists; pass --overwrite" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == before
    assert main(["build", m, "--model", str(tiny_model_path), "-o", "-", "--format", "geojson", "-q"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["type"] == "FeatureCollection" and doc["features"]
    assert main(["build", m, "--model", str(tiny_model_path), "-o", "-", "--format", "json", "-q"]) == 0
    G2 = nx.node_link_graph(json.loads(capsys.readouterr().out), edges="edges")
    assert G2.number_of_nodes() == G.number_of_nodes()


def test_build_batch_into_folder(tiny_model_path, building_dir, tmp_path, capsys):
    out = tmp_path / "out"
    maps = [str(building_dir / "synth_000.yaml"), str(building_dir / "synth_001.yaml")]
    assert main(["build", *maps, "--model", str(tiny_model_path), "-o", str(out), "-q", "-j", "2"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["synth_000.graphml", "synth_001.graphml"]


def test_train_cli_writes_a_loadable_model(building_dir, tmp_path, capsys):
    out = tmp_path / "m.json"
    code = main(["train", str(building_dir / "synth_000_labels.png"), "-o", str(out),
                 "--set", "training.n_samples=1500", "--set", "boosting.n_rounds=5", "--set", "training.hmm_runs=50"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "order:" in err and "validation rate:" in err
    m = load_model(out)
    assert m.provenance["maps"][0]["name"] == "synth_000_labels.png"
    assert m.provenance["maps"][0]["resolution_m"] == 0.1  # read from synth_000.yaml beside it


def test_class_quotas_proportional_with_floor_and_equal():
    from topomap.errors import ConfigError
    from topomap.training import class_quotas

    counts = np.array([700_000, 250_000, 50_000])
    assert class_quotas(counts, 90_000, sampling="equal").tolist() == [30_000] * 3
    assert class_quotas(counts, 100_000, min_class_share=0.0).tolist() == [70_000, 25_000, 5_000]
    # Doorways are lifted to the floor; the others split the rest 70 : 25.
    q = class_quotas(counts, 100_000, min_class_share=0.2)
    assert q[2] == 20_000 and abs(q[0] - 80_000 * 70 / 95) <= 1 and abs(q[1] - 80_000 * 25 / 95) <= 1
    # Water filling: lifting one class may push another under the floor, which is lifted too.
    q = class_quotas([9_000, 800, 200], 1_000, min_class_share=0.15)
    assert q.tolist() == [700, 150, 150]
    assert class_quotas(counts, 99, min_class_share=0.5).tolist() == [33, 33, 33]
    # Never more than a class has cells.
    assert class_quotas([10, 5000, 5000], 3_000, sampling="equal").tolist() == [10, 1000, 1000]
    assert class_quotas([9_000, 800, 200], 1_000, min_class_share=0.3).tolist() == [400, 300, 200]
    with pytest.raises(ConfigError, match="sampling"):
        class_quotas(counts, 10, sampling="random")


def test_training_records_priors_and_samples_in_proportion(tiny_model_path):
    m = load_model(tiny_model_path)
    prov = m.provenance
    cells = np.zeros(3)
    for entry in prov["maps"]:
        cells += [entry["cells"][c] for c in m.classes]
    priors = [prov["class_priors"][c] for c in m.classes]
    assert np.allclose(priors, cells / cells.sum())
    samples = np.array([prov["samples"][c] for c in m.classes], dtype=float)
    share = samples / samples.sum()
    floor = prov["settings"]["training"]["min_class_share"]
    assert np.all(share >= floor - 1e-3)
    big = share > floor + 1e-3  # classes above the floor keep their relative frequencies
    if big.sum() >= 2:
        r = (share[big] / share[big].sum()) / (cells[big] / cells[big].sum())
        assert np.allclose(r, 1.0, atol=0.02)
    assert prov["boosting_report"]["order_rate"] == prov["settings"]["boosting"]["order_rate"]


def test_segments_are_node_ids_also_with_doors_as_edges(tiny_model_path, building_dir):
    from topomap.pipeline import build

    grid = load_map(building_dir / "synth_000.yaml")
    model = load_model(tiny_model_path)
    plain = build(grid, model, load_config())
    assert np.array_equal(plain.segments, plain.regions.ids)
    r = build(grid, model, load_config(), doors_as_edges=True)
    seg = r.segments
    assert np.array_equal(seg > 0, grid.free)
    assert set(np.unique(seg[seg > 0]).tolist()) == set(int(n) for n in r.graph.nodes)
    # Every doorway cell that is no node went to a region within reach of it (a neighbour it joins).
    door = model.classes.index("doorway")
    gone = (r.labels == door) & (seg != r.regions.ids)
    assert gone.any()
    assert np.all(r.labels[gone] == door)
    assert np.all(r.regions.label[seg[gone] - 1] != door)
    # Every node lies on a free cell of its own segment, in both graphs; every edge has a length.
    for res in (plain, r):
        for n, d in res.graph.nodes(data=True):
            row, col = grid.world_to_cell(d["x"], d["y"])
            assert grid.free[row, col] and res.segments[row, col] == n
        assert all(e["length_m"] > 0 for *_, e in res.graph.edges(data=True))


def test_graph_nodes_are_the_graphs_and_the_segments_the_same_either_way(tiny_model_path, building_dir, monkeypatch):
    # pipeline.graph_nodes predicts build_graph's nodes (with and without doors as edges, on
    # synthetic buildings and random regions), so a warm build's segments, computed beside the
    # graph from that prediction, are those of the graph (and the same as a cold build's).
    import networkx as nx

    import topomap._jit
    from topomap.graph import build_graph
    from topomap.pipeline import build, graph_nodes, node_segments
    from topomap.regions import find_regions

    model = load_model(tiny_model_path)
    for name in ("synth_000.yaml", "synth_001.yaml"):
        grid = load_map(building_dir / name)
        for dae in (False, True):
            runs = []
            for cold in (False, True):
                monkeypatch.setattr(topomap._jit, "compiled_any", lambda cold=cold: cold)
                runs.append(build(grid, model, load_config(), doors_as_edges=dae))
            warm, cold = runs
            assert np.array_equal(warm.segments, cold.segments)
            assert graph_nodes(warm.regions, model.classes, doors_as_edges=dae).tolist() == sorted(warm.graph.nodes)
            assert np.array_equal(warm.segments, node_segments(warm.regions.ids, warm.graph))
    rng = np.random.default_rng(3)
    classes = ["room", "corridor", "doorway"]
    for _ in range(20):
        lab = rng.integers(-1, 3, size=(int(rng.integers(2, 14)), int(rng.integers(2, 14))))
        reg = find_regions(lab)
        conf = np.where(lab >= 0, 0.5, 0.0)
        for dae in (False, True):
            G = build_graph(reg, lab, classes=classes, confidence=conf, resolution=0.1,
                            to_world=lambda r, c: (np.asarray(c, float), np.asarray(r, float)), doors_as_edges=dae)
            assert isinstance(G, nx.Graph)
            assert graph_nodes(reg, classes, doors_as_edges=dae).tolist() == sorted(G.nodes)


def test_node_segments_nearest_rule():
    import networkx as nx

    from topomap.pipeline import node_segments

    ids = np.array([[1, 1, 3, 3, 2, 2],
                    [1, 1, 3, 3, 2, 2]], dtype=np.int32)
    G = nx.Graph()
    G.add_nodes_from([1, 2])
    out = node_segments(ids, G)
    assert out.tolist() == [[1, 1, 1, 2, 2, 2], [1, 1, 1, 2, 2, 2]]


@pytest.mark.parametrize("seed", range(4))
def test_node_segments_take_a_nearest_kept_cell(seed):
    # random regions on a grid, some of them no node: every cell of those takes the id of a
    # kept cell at the smallest Euclidean distance (brute force over all kept cells)
    import networkx as nx

    from topomap.pipeline import node_segments

    rng = np.random.default_rng(seed)
    H, W = 40, 57
    ids = np.zeros((H, W), np.int32)
    n = 0
    for _ in range(14):
        r, c = rng.integers(0, H - 3), rng.integers(0, W - 3)
        h, w = rng.integers(2, 12), rng.integers(2, 12)
        n += 1
        ids[r:r + h, c:c + w] = n
    present = sorted(set(np.unique(ids)) - {0})
    G = nx.Graph()
    G.add_nodes_from([v for v in present if v % 3])
    out = node_segments(ids, G)
    keep = np.isin(ids, list(G.nodes))
    kr, kc = np.nonzero(keep)
    for r, c in zip(*np.nonzero((ids > 0) & ~keep)):
        d = (kr - r) ** 2 + (kc - c) ** 2
        assert d[(ids[kr, kc] == out[r, c])].min() == d.min()
    assert (out[keep] == ids[keep]).all() and (out[ids == 0] == 0).all()


def test_build_paints_geometric_doors(tiny_model_path, monkeypatch):
    """Two 4 m rooms joined by a 0.9 m gap in a wall, and a classifier that calls every cell
    room: the gap becomes a doorway between two room regions; with doors off the whole
    floor stays one room region."""
    import topomap.pipeline as pipeline
    from topomap.grid import FREE, OCCUPIED, grid_from_state

    state = np.full((44, 86), OCCUPIED, np.uint8)
    state[2:42, 2:84] = FREE
    state[2:42, 42:44] = OCCUPIED          # the wall, 0.2 m thick
    state[18:27, 42:44] = FREE             # its door: 9 cells = 0.9 m
    grid = grid_from_state(state, resolution=0.1, source="two_rooms")
    model = load_model(tiny_model_path)
    room, door = model.classes.index("room"), model.classes.index("doorway")

    def all_room(grid, model, config, progress=None):
        z = np.zeros((*grid.free.shape, len(model.classes)), np.float32)
        z[..., room] = 1.0
        return z

    monkeypatch.setattr(pipeline, "classify_cells", all_room)
    on = pipeline.build(grid, model, load_config())
    assert (on.labels[18:27, 42:44] == door).all()
    left, right, gap = on.regions.ids[10, 20], on.regions.ids[10, 64], on.regions.ids[22, 42]
    assert on.regions.n == 3 and len({left, right, gap}) == 3
    assert on.regions.label[left - 1] == on.regions.label[right - 1] == room
    assert {tuple(p) for p in on.regions.pairs.tolist()} == {tuple(sorted((left, gap))), tuple(sorted((right, gap)))}
    assert "doors" in on.seconds

    off = pipeline.build(grid, model, load_config(None, ["doors.enabled=false"]))
    assert off.regions.n == 1 and (off.labels[grid.free] == room).all()
    assert "doors" not in off.seconds


def test_class_argmax_equals_numpy():
    from topomap.pipeline import class_argmax

    rng = np.random.default_rng(4)
    p = rng.integers(0, 3, size=(7, 9, 4)).astype(np.float64)  # many exact ties
    free = rng.random((7, 9)) < 0.7
    for k in (1, 3, 4):
        want = np.where(free, np.argmax(p[..., :k], axis=2), -1).astype(np.int16)
        got = class_argmax(p, free, k)
        assert got.dtype == np.int16 and np.array_equal(got, want)
    z = p[..., :3].astype(np.float32)
    assert np.array_equal(class_argmax(z, free, 3), np.where(free, np.argmax(z, axis=2), -1))


@pytest.mark.parametrize("seed", range(4))
def test_relaxed_field_reads_equal_numpy_on_the_full_array(seed):
    # The pipeline reads labels and their probabilities straight from the relaxation's
    # padded planes; they must equal argmax / take_along_axis on the (H, W, L) array.
    from topomap.relaxation import relax_field

    rng = np.random.default_rng(seed)
    H, W = 9, 13
    free = rng.random((H, W)) < 0.6
    free[0, :] = False      # the box of the free cells is smaller than the map
    free[:, -2:] = False
    z = rng.integers(1, 4, size=(H, W, 3)).astype(np.float32)  # ties between classes
    R = rng.uniform(-0.5, 0.5, (4, 4))
    field = relax_field(z, free, R, n_iter=int(seed), tol=0.0)
    p = field.array()
    for k in (1, 2, 3):
        want = np.where(free, np.argmax(p[..., :k], axis=2), -1).astype(np.int16)
        got = field.argmax(k)
        assert got.dtype == np.int16 and np.array_equal(got, want)
    lab = np.where(free, rng.integers(0, 4, (H, W)), -1)
    lab[0, 0] = 3  # a wall label on a wall cell outside the box: p(wall) = 1
    want = np.take_along_axis(p, np.clip(lab, 0, None)[..., None], axis=2)[..., 0]
    want = np.where(lab >= 0, want, 0.0)
    assert np.array_equal(field.probability(lab), want)
    with pytest.raises(ValueError, match="labels must lie"):
        field.probability(np.full((H, W), 4))


def test_num_threads_is_numbas_number_without_launching_its_threading_layer():
    import subprocess
    import sys

    code = (
        "import numba\n"
        "from numba.np.ufunc import parallel\n"
        "from topomap._jit import num_threads\n"
        "n = num_threads()\n"
        "assert not parallel._is_initialized\n"
        "assert n == numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS, n\n"
        "numba.set_num_threads(1)\n"
        "assert num_threads() == 1\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
