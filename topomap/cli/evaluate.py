"""``topomap evaluate labels|segments``: scores against ground truth (DESIGN §11)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from topomap.cli import app
from topomap.cli.options import LegendOpt

evaluate_app = typer.Typer(help="Score labels or segments against ground truth.", no_args_is_help=True)
app.add_typer(evaluate_app, name="evaluate")

JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON.")]


def _read_image(path: Path, *, mode: str):
    from topomap.errors import LabelError, MapError
    from topomap.grid import read_image

    try:
        return read_image(path, max_cells=50_000_000, mode=mode)
    except MapError as exc:
        raise LabelError(str(exc)) from None


@evaluate_app.command("labels")
def labels_cmd(
    pred: Annotated[Path, typer.Argument(metavar="PRED", help="Label PNG written by build --labels.")],
    truth: Annotated[Path, typer.Argument(metavar="TRUTH", help="Labelled ground-truth map.")],
    legend: LegendOpt = None,
    truth_legend: Annotated[Path | None, typer.Option("--truth-legend", help="Legend of TRUTH (default: --legend).")] = None,
    json_out: JsonOpt = False,
) -> None:
    """Per-cell classification rate and confusion matrix."""
    from topomap.errors import LabelError
    from topomap.evaluate import label_rates
    from topomap.legend import load_legend

    leg = load_legend(legend)
    tleg = load_legend(truth_legend) if truth_legend else leg
    if tleg.classes != leg.classes:
        raise LabelError(f"{tleg.source}: classes {list(tleg.classes)} differ from {list(leg.classes)}")
    p = leg.classify(_read_image(pred, mode="RGB"), where=str(pred))
    t = tleg.classify(_read_image(truth, mode="RGB"), where=str(truth))
    if p.shape != t.shape:
        raise LabelError(f"{pred}: size {p.shape[1]} × {p.shape[0]} differs from {truth}'s {t.shape[1]} × {t.shape[0]}")
    score = label_rates(p, t, n_classes=len(leg.classes))
    if json_out:
        typer.echo(json.dumps(score.to_dict(leg.classes)))
    else:
        typer.echo(score.format(leg.classes))


@evaluate_app.command("segments")
def segments_cmd(
    segments: Annotated[Path, typer.Argument(metavar="SEGMENTS", help="16-bit region-id PNG (build --segments).")],
    gt: Annotated[Path, typer.Argument(metavar="GT", help="Ground-truth segmentation image (benchmark style).")],
    json_out: JsonOpt = False,
) -> None:
    """Room-segmentation recall and precision, as the benchmark computes them."""
    from topomap.errors import LabelError
    from topomap.evaluate import segmentation_scores

    seg = _read_image(segments, mode="I")
    if seg.ndim != 2:
        raise LabelError(f"{segments}: expected a single-channel image of region ids")
    g = _read_image(gt, mode="L")
    if seg.shape != g.shape:
        raise LabelError(f"{segments}: size {seg.shape[1]} × {seg.shape[0]} differs from {gt}'s {g.shape[1]} × {g.shape[0]}")
    score = segmentation_scores(seg.astype("int64"), g)
    if json_out:
        typer.echo(json.dumps(score.to_dict()))
    else:
        typer.echo(score.format())
