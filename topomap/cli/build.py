"""``topomap build MAP...``: the semantic topological map of each map (DESIGN §13)."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from topomap.cli import app
from topomap.cli.options import (
    ConfigOpt,
    LegendOpt,
    ModelOpt,
    OverwriteOpt,
    QuietOpt,
    Reporter,
    ResolutionOpt,
    SetOpt,
    VerboseOpt,
)


class GraphFormat(str, Enum):
    graphml = "graphml"
    json = "json"
    geojson = "geojson"


_SUFFIX = {"graphml": ".graphml", "json": ".json", "geojson": ".geojson"}
_PICTURES = ("segments", "labels", "raw_labels", "overlay")


@dataclass(frozen=True)
class Job:
    """One map's build: where to read, where each output goes (None = not asked for)."""

    map_path: Path
    graph_out: Path | str | None
    pictures: dict[str, Path | None]


@dataclass(frozen=True)
class Shared:
    """What every job of a batch shares (picklable, for -j worker processes)."""

    fmt: str
    model_path: Path | None
    config_path: Path | None
    overrides: tuple[str, ...]
    legend_path: Path | None
    resolution: float | None
    doors_as_edges: bool
    overwrite: bool
    quiet: bool
    verbose: bool
    threads: int | None


def _infer_format(out: str | None, fmt: GraphFormat | None) -> str:
    if fmt is not None:
        return fmt.value
    if out and out != "-":
        suffix = Path(out).suffix.lower()
        for name, ext in _SUFFIX.items():
            if suffix == ext:
                return name
    return "graphml"


def plan_jobs(maps: list[Path], out: str | None, fmt: str, pictures: dict[str, Path | None]) -> list[Job]:
    """Decide every output path before any work (usage errors come first)."""
    from topomap.errors import UsageError

    several = len(maps) > 1
    if several and out == "-":
        raise UsageError("-o -: stdout takes the graph of one map only; give a folder for several maps")
    stems = [m.stem for m in maps]
    if several and len(set(stems)) != len(stems):
        dup = sorted({s for s in stems if stems.count(s) > 1})
        raise UsageError(f"several maps are named {dup[0]!r}; their outputs would collide in one folder")
    out_dir: Path | None = None
    if out is None:
        out_dir = Path(".")
    elif out != "-" and (several or out.endswith(os.sep) or Path(out).is_dir()):
        out_dir = Path(out)
    if several:
        for name, p in pictures.items():
            if p is not None and not p.is_dir():
                flag = "--" + name.replace("_", "-")
                raise UsageError(f"{flag} {p}: with several maps this must be an existing folder")
    jobs = []
    for m in maps:
        graph_out: Path | str = out_dir / (m.stem + _SUFFIX[fmt]) if out_dir is not None else (out if out == "-" else Path(out))
        pics = {}
        for name, p in pictures.items():
            if p is not None and p.is_dir():
                p = p / f"{m.stem}_{name}.png"
            pics[name] = p
        jobs.append(Job(m, graph_out, pics))
    seen: dict[str, str] = {}
    for job in jobs:
        named = [("-o", job.graph_out)] + [("--" + n.replace("_", "-"), p) for n, p in job.pictures.items()]
        for flag, p in named:
            if p is None or str(p) == "-":
                continue
            key = str(Path(p).resolve())
            if key in seen:
                raise UsageError(f"{p}: given twice as an output (both {seen[key]} and {flag})")
            seen[key] = flag
    return jobs


def run_job(job: Job, shared: Shared) -> tuple[bool, str]:
    """Build one map and write its outputs; returns (ok, message). Never raises our errors."""
    import time

    from topomap.errors import TopomapError

    reporter = Reporter(quiet=shared.quiet, verbose=shared.verbose)
    try:
        t0 = time.perf_counter()
        seconds, summary = _build_and_write(job, shared, reporter)
        return True, f"{job.map_path}: {summary} in {time.perf_counter() - t0:.2f} s"
    except TopomapError as exc:
        return False, str(exc)
    except MemoryError:
        return False, f"{job.map_path}: out of memory"


def _build_and_write(job: Job, shared: Shared, reporter: Reporter):
    import numba

    from topomap import graph as graph_io
    from topomap import render
    from topomap.cli.options import load_grid
    from topomap.config import load_config
    from topomap.io import atomic_write, check_writable
    from topomap.legend import load_legend
    from topomap.model import load_model
    from topomap.pipeline import build

    if shared.threads:
        numba.set_num_threads(shared.threads)
    outputs = [job.graph_out] + [p for p in job.pictures.values() if p is not None]
    for p in outputs:
        if p is not None and str(p) != "-":
            check_writable(Path(p), overwrite=shared.overwrite)
    cfg = load_config(shared.config_path, shared.overrides)
    legend = load_legend(shared.legend_path)
    model = load_model(shared.model_path)
    if legend.classes != model.classes and any(job.pictures[n] for n in ("labels", "raw_labels", "overlay")):
        from topomap.errors import LabelError

        raise LabelError(
            f"{legend.source}: legend classes {list(legend.classes)} differ from the model's {list(model.classes)}"
        )
    grid = load_grid(job.map_path, resolution=shared.resolution, config=cfg, reporter=reporter)
    last = {"stage": None, "quarter": 0}

    def progress(stage: str, frac: float) -> None:
        quarter = int(4 * frac)
        if stage != last["stage"] or (stage == "classify" and quarter > last["quarter"] and frac < 1):
            done = f" {25 * quarter} %" if stage == "classify" else ""
            reporter.progress(f"{job.map_path}: {stage}{done}")
            last["stage"], last["quarter"] = stage, quarter

    result = build(grid, model, cfg, doors_as_edges=shared.doors_as_edges,
                   model_name=str(shared.model_path or "default model"), progress=progress)
    G = result.graph
    writer = {"graphml": graph_io.to_graphml, "json": graph_io.to_json, "geojson": graph_io.to_geojson}[shared.fmt]
    blobs: list[tuple[Path | str, bytes]] = []
    if job.graph_out is not None:
        blobs.append((job.graph_out, writer(G)))
    colours = legend.paint
    pics = job.pictures
    if pics.get("labels"):
        blobs.append((pics["labels"], render.png_bytes(render.render_labels(result.labels, colours=colours))))
    if pics.get("raw_labels"):
        blobs.append((pics["raw_labels"], render.png_bytes(render.render_labels(result.raw_labels, colours=colours))))
    if pics.get("segments"):
        blobs.append((pics["segments"], render.png_bytes(render.render_segments(result.segments))))
    if pics.get("overlay"):
        img = render.render_overlay(grid.state, result.labels, result.regions, G, colours=colours,
                                    to_cell=grid.world_to_cell_float, classes=model.classes,
                                    excluded=result.places.excluded)
        blobs.append((pics["overlay"], render.png_bytes(img)))
    for path, data in blobs:
        atomic_write(path, data, overwrite=shared.overwrite)
    counts = {}
    for _, d in G.nodes(data=True):
        counts[d.get("label")] = counts.get(d.get("label"), 0) + 1
    parts = ", ".join(f"{n} {c}" for c, n in sorted(counts.items(), key=lambda kv: str(kv[0])))
    where = "stdout" if str(job.graph_out) == "-" else str(job.graph_out)
    return result.seconds, f"{G.number_of_nodes()} regions ({parts}), {G.number_of_edges()} edges → {where}"


def _worker_init(threads: int) -> None:
    import numba

    numba.set_num_threads(threads)


@app.command("build")
def build_cmd(
    maps: Annotated[list[Path], typer.Argument(metavar="MAP...", help="Map images or their YAMLs.")],
    out: Annotated[
        Optional[str],
        typer.Option("--output", "-o", help="Graph file, folder (several maps), or - for stdout. "
                     "Default: <stem>.<ext> in the current folder."),
    ] = None,
    fmt: Annotated[Optional[GraphFormat], typer.Option("--format", "-f", help="Graph format (default from -o's suffix, else graphml).")] = None,
    model: ModelOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    segments: Annotated[Optional[Path], typer.Option("--segments", help="16-bit PNG of region ids (id = node id).")] = None,
    labels: Annotated[Optional[Path], typer.Option("--labels", help="PNG of the final per-cell classes.")] = None,
    raw_labels: Annotated[Optional[Path], typer.Option("--raw-labels", help="PNG of the classifier's own labels.")] = None,
    legend: LegendOpt = None,
    overlay: Annotated[Optional[Path], typer.Option("--overlay", help="PNG picture: map, regions, graph.")] = None,
    doors_as_edges: Annotated[bool, typer.Option("--doors-as-edges", help="Doorways become edges between the regions they join.")] = False,
    resolution: ResolutionOpt = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Maps built in parallel (processes).", min=1)] = 1,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
    overwrite: OverwriteOpt = False,
) -> int:
    """Label every free cell, find regions, and write the topological graph."""
    from topomap.config import load_config

    reporter = Reporter(quiet=quiet, verbose=verbose)
    load_config(config, set_ or ())  # bad settings are one error, not one per map
    fmt_name = _infer_format(out, fmt)
    pictures = {"segments": segments, "labels": labels, "raw_labels": raw_labels, "overlay": overlay}
    plan = plan_jobs(list(maps), out, fmt_name, pictures)
    if out is not None and out != "-" and len(maps) > 1:
        Path(out).mkdir(parents=True, exist_ok=True)
    cores = os.cpu_count() or 1
    workers = min(jobs, len(plan))
    shared = Shared(fmt_name, model, config, tuple(set_ or ()), legend, resolution, doors_as_edges, overwrite,
                    quiet, verbose, max(1, cores // workers) if workers > 1 else None)
    failures = 0
    if workers <= 1:
        results = (run_job(j, shared) for j in plan)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                                   initargs=(shared.threads,))
        results = pool.map(run_job, plan, [shared] * len(plan))
    for ok, message in results:
        if ok:
            reporter.info(message)
        else:
            failures += 1
            reporter.error(message)
    if workers > 1:
        pool.shutdown()
    if len(plan) > 1:
        reporter.info(f"{len(plan) - failures} of {len(plan)} maps built")
    if failures:
        raise typer.Exit(1)
    return 0
