"""``topomap train LABELED... -o MODEL``: a model from labelled maps (DESIGN §6)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from topomap.cli import app
from topomap.cli.options import ConfigOpt, LegendOpt, OverwriteOpt, QuietOpt, Reporter, ResolutionOpt, SetOpt, VerboseOpt


@app.command()
def train(
    labeled: Annotated[list[Path], typer.Argument(metavar="LABELED...", help="Labelled map images.")],
    out: Annotated[Path, typer.Option("--output", "-o", help="Model file to write (JSON).")],
    legend: LegendOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    resolution: ResolutionOpt = None,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """Train the place classifier, relaxation and HMM statistics on labelled maps."""
    from topomap.config import load_config
    from topomap.io import atomic_write, check_writable
    from topomap.legend import load_legend
    from topomap.training import read_labelled_map, train_model

    reporter = Reporter(quiet=quiet, verbose=verbose)
    check_writable(out, overwrite=overwrite)
    cfg = load_config(config, set_ or ())
    leg = load_legend(legend)
    maps = [read_labelled_map(p, leg, resolution=resolution, max_cells=cfg.map.max_cells) for p in labeled]
    model, report = train_model(maps, leg, cfg, progress=reporter.info, detail=reporter.detail)
    atomic_write(out, model.to_bytes(), overwrite=overwrite)
    br = report["boosting_report"]
    order = list(br.get("chosen_order") or model.decision_list.classes)
    reporter.info(f"order: {' > '.join(order)}")
    for item in _chosen_binaries(br, order):
        rates = ", ".join(f"{k.split('_')[0]} {100 * item[k]:.2f} %" for k in ("training_rate", "validation_rate")
                          if item.get(k) is not None)
        reporter.info(f"  {item['positive']} vs {' + '.join(item['negatives'])}: {rates}")
    if br.get("validation_rate") is not None:
        reporter.info(f"validation rate: {100 * br['validation_rate']:.2f} %")
    reporter.info(f"training rate: {100 * report['training_rate']:.2f} %")
    s = report["seconds"]
    reporter.info(f"wrote {out} (scans+features {s['scans_and_features']} s, boosting {s['boosting']} s)")


def _chosen_binaries(report: dict, order: list[str]):
    """The binary classifiers of the chosen decision order, in order."""
    by_key = {(b["positive"], tuple(sorted(b["negatives"]))): b for b in report.get("binary", [])}
    for k in range(len(order) - 1):
        item = by_key.get((order[k], tuple(sorted(order[k + 1:]))))
        if item is not None:
            yield item
