"""Shared fixtures: a small synthetic building and a tiny model trained on it (once per session)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def building_dir(tmp_path_factory) -> Path:
    """Two small labelled synthetic buildings (0.1 m, ≤ 20 m): synth_000, synth_001."""
    from topomap.synth import synth_buildings

    out = tmp_path_factory.mktemp("synth")
    synth_buildings(out, count=2, seed=3, max_extent_m=20.0, resolution_m=0.1)
    return out


@pytest.fixture(scope="session")
def tiny_model_path(building_dir, tmp_path_factory) -> Path:
    """A model trained quickly (3000 samples, T = 15) on the two buildings.

    Its tests build whole maps; with numba off (``make test-nojit``, for coverage of the kernel
    bodies) one such build takes minutes, so they are skipped there.
    """
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        pytest.skip("whole-map builds take minutes each with numba off")
    from topomap.config import load_config
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map, train_model

    legend = load_legend(None)
    maps = [read_labelled_map(p, legend) for p in sorted(building_dir.glob("*_labels.png"))]
    config = load_config(None, ["training.n_samples=3000", "boosting.n_rounds=15", "training.hmm_runs=200",
                                 "training.hmm_distance_runs=100", "training.hmm_walk_poses=60",
                                 # no region step: tests/test_region_classes.py learns its own
                                 "region_classes.train=false"])
    model, _ = train_model(maps, legend, config)
    path = tmp_path_factory.mktemp("model") / "tiny.json"
    path.write_bytes(model.to_bytes())
    return path
