"""``topomap scan MAP --at X,Y``: one simulated scan, in metres."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from topomap.cli import app
from topomap.cli.options import ConfigOpt, Reporter, ResolutionOpt, SetOpt, load_grid, parse_point


def scan_at(map_path: Path, at: str, *, resolution, config, set_):
    """Load the map, find the free cell containing (x, y), simulate its scan as ``build`` does
    (:func:`topomap.pipeline.scan_blocking`: small free-standing objects are transparent)."""
    import numpy as np

    from topomap.config import load_config
    from topomap.errors import MapError
    from topomap.pipeline import scan_blocking
    from topomap.raycast import cast_scans

    cfg = load_config(config, set_ or ())
    x, y = parse_point(at)
    grid = load_grid(map_path, resolution=resolution, config=cfg, reporter=Reporter())
    row, col = grid.world_to_cell(x, y)
    if not grid.contains(row, col):
        raise MapError(f"{map_path}: point ({x:g}, {y:g}) is outside the map")
    if not grid.free[row, col]:
        raise MapError(f"{map_path}: point ({x:g}, {y:g}) is in cell (row {row}, col {col}), which is not free")
    ranges = cast_scans(
        scan_blocking(grid, cfg),
        np.array([row]),
        np.array([col]),
        resolution=grid.resolution,
        n_beams=cfg.scan.n_beams,
        max_range=cfg.scan.max_range_m,
    )[0]
    cx, cy = grid.cell_to_world(row, col)
    return cfg, float(cx), float(cy), ranges


@app.command()
def scan(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="Map image or its YAML.")],
    at: Annotated[str, typer.Option("--at", help="X,Y in metres (map frame).", metavar="X,Y")],
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    resolution: ResolutionOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Simulate the laser scan at the centre of the free cell containing X,Y."""
    cfg, x, y, ranges = scan_at(map_path, at, resolution=resolution, config=config, set_=set_)
    doc = {
        "x": round(x, 9),
        "y": round(y, 9),
        "n_beams": cfg.scan.n_beams,
        "max_range": cfg.scan.max_range_m,
        "ranges": [round(float(r), 6) for r in ranges],
    }
    if json_out:
        typer.echo(json.dumps(doc))
    else:
        typer.echo(f"scan at ({x:.3f}, {y:.3f}) m, {cfg.scan.n_beams} beams, max range {cfg.scan.max_range_m:g} m")
        step = 360.0 / cfg.scan.n_beams
        for k, r in enumerate(doc["ranges"]):
            typer.echo(f"{k * step:8.2f}°  {r:.4f} m")
