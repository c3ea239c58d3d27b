"""``topomap synth -o DIR``: labelled synthetic buildings."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from topomap.cli import app
from topomap.cli.options import QuietOpt, Reporter


@app.command()
def synth(
    out: Annotated[Path, typer.Option("--output", "-o", help="Folder to write the buildings into.")],
    count: Annotated[int, typer.Option("--count", "-n", help="Number of buildings.", min=1)] = 8,
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed, same bytes).", min=0)] = 0,
    max_extent_m: Annotated[
        float, typer.Option("--max-extent-m", help="Largest building side (m).", min=5.0)
    ] = 60.0,
    resolution: Annotated[
        Optional[float], typer.Option("--resolution", help="Fixed m/cell (default: varied 0.025–0.1).", min=0.01)
    ] = None,
    furniture: Annotated[
        Optional[bool], typer.Option("--furniture/--no-furniture", help="Force clutter on or off.")
    ] = None,
    kinds: Annotated[
        Optional[str], typer.Option("--kinds", help="Comma-separated building types to rotate over "
                                    "(default: the standard ones; 'polyring' only when named, e.g. --kinds all,polyring).")
    ] = None,
    passage_prob: Annotated[
        float, typer.Option("--passage-prob", help="Share of buildings with a corridor stretch without rooms "
                            "(a passage between wings).", min=0.0, max=1.0)
    ] = 0.0,
    quiet: QuietOpt = False,
) -> None:
    """Write procedural office/lab buildings: map (PGM + YAML), labels, ground-truth segmentation."""
    from topomap.errors import OutputError
    from topomap.synth import KINDS, synth_buildings

    reporter = Reporter(quiet=quiet)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    params = {"max_extent_m": max_extent_m, "passage_prob": passage_prob}
    if resolution is not None:
        params["resolution_m"] = resolution
    if furniture is not None:
        params["furniture_prob"] = 1.0 if furniture else 0.0
    if kinds is not None:
        names = [k.strip() for k in kinds.split(",") if k.strip()]
        params["kinds"] = tuple(x for k in names for x in (KINDS if k == "all" else (k,)))
    out.mkdir(parents=True, exist_ok=True)
    buildings = synth_buildings(out, count=count, seed=seed, progress=reporter.info, **params)
    reporter.info(f"wrote {len(buildings)} buildings to {out}")
