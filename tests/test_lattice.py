"""The coarse-lattice classification (topomap/lattice.py) against its plain-loop reference, the
exact path against the reference caster, and the fast path against the exact one."""

from __future__ import annotations

import numpy as np
import pytest

from tests.naive_lattice import naive_refine
from tests.naive_raycast import naive_scans
from topomap.config import load_config
from topomap.errors import ConfigError
from topomap.features import compute_features
from topomap.grid import load_map
from topomap.lattice import EXACT, FILLED, lattice_levels, refine_lattice
from topomap.model import load_model
from topomap.pipeline import build, classify_cells, scan_blocking


def _smooth_field(rng, H, W, K):
    """Histograms that vary slowly with a few sharp class borders, like a classifier's."""
    yy, xx = np.mgrid[0:H, 0:W]
    logits = np.stack([np.sin(xx / (3 + 2 * k) + k) + np.cos(yy / (4 + k)) for k in range(K)], axis=2)
    logits += 0.3 * rng.normal(size=logits.shape)
    e = np.exp(3 * logits)
    return (e / e.sum(axis=2, keepdims=True)).astype(np.float32)


@pytest.mark.parametrize("levels, margin, min_nb, seed", [(1, 0.1, 1, 0), (2, 0.1, 1, 1), (3, 0.05, 2, 2),
                                                          (2, 0.0, 1, 3), (0, 0.1, 1, 4)])
def test_refine_matches_reference(levels, margin, min_nb, seed):
    rng = np.random.default_rng(seed)
    H, W, K = 37, 45, 3
    free = rng.random((H, W)) > 0.12          # scattered obstacles
    free[10, 3:40] = False                    # a wall with a gap
    free[10, 20:23] = True
    free[:, 30] = False                       # a wall across the whole map
    z0 = _smooth_field(rng, H, W, K)
    asked = []

    def exact(rows, cols):
        assert free[rows, cols].all()
        asked.append(len(rows))
        return z0[rows, cols]

    z, state = refine_lattice(free, exact, K, levels=levels, margin=margin, min_neighbours=min_nb)
    zr, sr = naive_refine(free, lambda r, c: z0[r, c], K, levels=levels, margin=margin, min_neighbours=min_nb)
    np.testing.assert_array_equal(state, sr)
    np.testing.assert_array_equal(z, zr)
    assert ((state > 0) == free).all()
    np.testing.assert_array_equal(z[state == EXACT], z0[state == EXACT])
    assert not z[~free].any()
    if levels:
        # both branches ran, and a filled cell keeps the class all its neighbours had
        assert (state == FILLED).sum() > 0.2 * free.sum() and (state == EXACT).sum() > free.sum() / 4 ** levels
        assert len(asked) == levels + 1
    else:
        assert (state == EXACT).sum() == free.sum() and len(asked) == 1


def test_fill_never_crosses_a_wall():
    # two rooms split by a one-cell wall; left room class 0, right class 1, decisively
    H, W = 9, 17
    free = np.ones((H, W), bool)
    free[:, 8] = False
    z0 = np.zeros((H, W, 2), np.float32)
    z0[:, :8] = (0.9, 0.1)
    z0[:, 9:] = (0.2, 0.8)
    z, state = refine_lattice(free, lambda r, c: z0[r, c], 2, levels=1, margin=0.1)
    np.testing.assert_array_equal(np.argmax(z, axis=2)[free], np.argmax(z0, axis=2)[free])
    # the cells at column 9 have their row neighbours at 8 (wall: no vote) and 10: filled
    assert (state[1::2, 9] == FILLED).all()
    # a cell whose lattice neighbour is free but behind the wall is computed: open a gap
    free2 = free.copy()
    free2[4, 8] = True
    z0[4, 8] = (0.5, 0.5)
    z2, state2 = refine_lattice(free2, lambda r, c: z0[r, c], 2, levels=1, margin=0.1)
    assert state2[4, 8] == EXACT                 # its two neighbours disagree
    # no cell's neighbour box holds a wall cell where it filled
    np.testing.assert_array_equal(np.argmax(z2, axis=2)[free2], np.argmax(z0, axis=2)[free2])


def test_lattice_levels():
    assert lattice_levels(0.2, 0.05) == 2
    assert lattice_levels(0.2, 0.1) == 1
    assert lattice_levels(0.2, 0.025) == 3
    assert lattice_levels(0.19, 0.05) == 1
    assert lattice_levels(0.2, 0.3) == 0
    assert lattice_levels(0.0, 0.05) == 0


@pytest.fixture(scope="module")
def small_map(building_dir):
    return load_map(building_dir / "synth_000.yaml")


def test_exact_path_against_reference_caster(small_map, tiny_model_path):
    model = load_model(tiny_model_path)
    cfg = load_config(None, ["scan.exact=true"])
    z, state = classify_cells(small_map, model, cfg, return_state=True)
    free = small_map.free
    assert ((state == EXACT) == free).all()
    rows, cols = np.nonzero(free)
    pick = np.random.default_rng(0).choice(len(rows), size=25, replace=False)
    r, c = rows[pick], cols[pick]
    ranges = naive_scans(scan_blocking(small_map, cfg), r, c, resolution=small_map.resolution,
                         n_beams=cfg.scan.n_beams, max_range=cfg.scan.max_range_m)
    want = model.histogram(compute_features(ranges, spec=model.features))
    np.testing.assert_allclose(z[r, c], want, atol=1e-5)


# L = 1 and L = 2 at 0.1 m; measured with the tiny model: 99.0 % / 98.2 % of the cells agree,
# mean largest |dz| 0.021 / 0.034
@pytest.mark.parametrize("spacing, min_agree, max_dz", [("0.2", 0.98, 0.03), ("0.4", 0.97, 0.045)])
def test_fast_path_against_exact_path(small_map, tiny_model_path, spacing, min_agree, max_dz):
    model = load_model(tiny_model_path)
    z0 = classify_cells(small_map, model, load_config(None, ["scan.exact=true"]))
    cfg = load_config(None, ["scan.exact=false", f"scan.lattice_spacing_m={spacing}"])
    z, state = classify_cells(small_map, model, cfg, return_state=True)
    free = small_map.free
    exact = state == EXACT
    # the cells the fast path computes are computed exactly as the exact path does
    np.testing.assert_array_equal(z[exact], z0[exact])
    filled = state == FILLED
    assert filled.sum() > 0.4 * free.sum()
    # overall agreement of the most likely class, and of the histograms
    agree = (np.argmax(z, axis=2) == np.argmax(z0, axis=2))[free].mean()
    assert agree >= min_agree
    assert np.abs(z - z0)[free].max(axis=1).mean() < max_dz
    # deterministic
    z2, state2 = classify_cells(small_map, model, cfg, return_state=True)
    assert np.array_equal(z, z2) and np.array_equal(state, state2)


def test_build_exact_and_fast_agree(small_map, tiny_model_path):
    model = load_model(tiny_model_path)
    a = build(small_map, model, load_config(None, ["scan.exact=true"]), doors_as_edges=True)
    b = build(small_map, model, load_config(None, ["scan.exact=false"]), doors_as_edges=True)
    free = small_map.free & (a.labels >= 0)
    assert (a.labels == b.labels)[free].mean() >= 0.99  # measured 99.87 %
    assert abs(a.graph.number_of_nodes() - b.graph.number_of_nodes()) <= 2


@pytest.mark.parametrize("setting", ["scan.lattice_spacing_m=-1", "scan.lattice_margin=-0.1", "scan.exact=2"])
def test_bad_lattice_settings(setting):
    with pytest.raises(ConfigError):
        load_config(None, [setting])
