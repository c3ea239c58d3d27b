"""``topomap info MAP``: what topomap reads from a map."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from topomap.cli import app
from topomap.cli.options import ConfigOpt, Reporter, ResolutionOpt, SetOpt, load_grid


@app.command()
def info(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="Map image or its YAML.")],
    resolution: ResolutionOpt = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Print size, resolution, origin, cell counts and free area of a map."""
    from topomap.config import load_config

    cfg = load_config(config, set_ or ())
    grid = load_grid(map_path, resolution=resolution, config=cfg, reporter=Reporter())
    s = grid.summary()
    if json_out:
        typer.echo(json.dumps(s, indent=2, default=str))
        return
    defaults = set(s.get("defaults", ()))
    mark = lambda key: "  (default)" if key in defaults else ""  # noqa: E731
    ox, oy, oyaw = s["origin"]
    lines = [
        f"map         {map_path}",
        f"image       {s['image']}",
        f"size        {s['width']} × {s['height']} cells "
        f"({s['width'] * s['resolution']:.2f} × {s['height'] * s['resolution']:.2f} m)",
        f"resolution  {s['resolution']:g} m/cell{mark('resolution')}",
        f"origin      [{ox:g}, {oy:g}, {oyaw:g}]{mark('origin')}",
        f"mode        {s['mode']}{mark('mode')}, negate {int(s['negate'])}{mark('negate')}",
        f"thresholds  occupied > {s['thresholds']['occupied']:g}{mark('occupied_thresh')}, "
        f"free < {s['thresholds']['free']:g}{mark('free_thresh')}",
        f"free        {s['n_free']} cells",
        f"occupied    {s['n_occupied']} cells",
        f"unknown     {s['n_unknown']} cells",
        f"free area   {s['free_area_m2']:.2f} m²",
    ]
    typer.echo("\n".join(lines))
