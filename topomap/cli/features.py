"""``topomap features MAP --at X,Y``: the feature vector of one scan, by name."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from topomap.cli import app
from topomap.cli.options import ConfigOpt, ResolutionOpt, SetOpt
from topomap.cli.scan import scan_at


@app.command()
def features(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="Map image or its YAML.")],
    at: Annotated[str, typer.Option("--at", help="X,Y in metres (map frame).", metavar="X,Y")],
    json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    resolution: ResolutionOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Compute the scan features at the free cell containing X,Y."""
    from topomap.features import compute_features, spec_from_config

    cfg, x, y, ranges = scan_at(map_path, at, resolution=resolution, config=config, set_=set_)
    spec = spec_from_config(cfg)
    values = compute_features(ranges[None, :], spec=spec)[0]
    names = list(spec.names)
    if json_out:
        typer.echo(json.dumps({"x": x, "y": y, "names": names, "values": [float(v) for v in values]}))
    else:
        width = max(len(n) for n in names)
        for n, v in zip(names, values):
            typer.echo(f"{n:<{width}}  {float(v):.6g}")
