"""``topomap build MAP...``: the semantic topological map of each map (DESIGN §13)."""

from __future__ import annotations

import os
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
    def is_folder(p: Path) -> bool:  # an existing folder, or the -o folder this batch creates
        return p.is_dir() or (out_dir is not None and several and p.resolve() == out_dir.resolve())

    if several:
        for name, p in pictures.items():
            if p is not None and not is_folder(p):
                flag = "--" + name.replace("_", "-")
                raise UsageError(f"{flag} {p}: with several maps this must be an existing folder")
    jobs = []
    for m in maps:
        graph_out: Path | str = out_dir / (m.stem + _SUFFIX[fmt]) if out_dir is not None else (out if out == "-" else Path(out))
        pics = {}
        for name, p in pictures.items():
            if p is not None and is_folder(p):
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


def make_tasks(plan: list[Job], fmt: str, options) -> list:
    """The batch tasks of a plan: each map with its outputs as (format, path) pairs."""
    from topomap.batch import MapTask

    tasks = []
    for job in plan:
        outputs = []
        if job.graph_out is not None:
            outputs.append((fmt, str(job.graph_out)))
        outputs += [(name, str(p)) for name, p in job.pictures.items() if p is not None]
        tasks.append(MapTask(str(job.map_path), tuple(outputs), options))
    return tasks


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
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Maps built in parallel (local processes).", min=1)] = 1,
    dask: Annotated[
        Optional[str],
        typer.Option("--dask", metavar="ADDRESS", help="Run the maps on Dask: tcp://host:8786 (a running "
                     "scheduler) or local[:N] (a LocalCluster of N workers). Needs: pip install 'topomap[dask]'."),
    ] = None,
    summary: Annotated[
        Optional[Path],
        typer.Option("--summary", help="CSV, one row per map: map, status, error, seconds, regions by class, "
                     "output paths."),
    ] = None,
    skip_existing: Annotated[
        bool, typer.Option("--skip-existing", help="Skip maps whose outputs all exist (resume a batch); "
                           "only the missing outputs of the others are written.")
    ] = False,
    quiet: QuietOpt = False,
    verbose: VerboseOpt = False,
    overwrite: OverwriteOpt = False,
) -> int:
    """Label every free cell, find regions, and write the topological graph."""
    from topomap.batch import dask_client, import_dask, parse_dask
    from topomap.config import load_config
    from topomap.errors import UsageError

    reporter = Reporter(quiet=quiet, verbose=verbose)
    load_config(config, set_ or ())  # bad settings are one error, not one per map
    if dask is not None:
        if jobs != 1:
            raise UsageError("--dask and -j: choose one (Dask decides the parallelism by its workers)")
        parse_dask(dask)
    if overwrite and skip_existing:
        raise UsageError("--overwrite and --skip-existing: choose one")
    fmt_name = _infer_format(out, fmt)
    pictures = {"segments": segments, "labels": labels, "raw_labels": raw_labels, "overlay": overlay}
    plan = plan_jobs(list(maps), out, fmt_name, pictures)
    if dask is not None:
        import_dask()  # says how to install it
        import logging

        # distributed's own INFO/WARNING chatter (workers starting, closing) is not ours to show.
        logging.getLogger("distributed").setLevel(logging.WARNING if verbose else logging.ERROR)
    # Reach the scheduler (or start the LocalCluster) before anything is written.
    client, cluster = (None, None) if dask is None else dask_client(dask)
    try:
        return _build_batch(plan, out=out, maps=maps, fmt_name=fmt_name, model=model, config=config, set_=set_,
                            legend=legend, resolution=resolution, doors_as_edges=doors_as_edges, jobs=jobs,
                            dask=dask, client=client, summary=summary, skip_existing=skip_existing,
                            overwrite=overwrite, quiet=quiet, reporter=reporter)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _build_batch(plan, *, out, maps, fmt_name, model, config, set_, legend, resolution, doors_as_edges, jobs,
                 dask, client, summary, skip_existing, overwrite, quiet, reporter) -> int:
    from topomap.batch import BuildOptions, check_summary, parse_dask

    if out is not None and out != "-" and len(maps) > 1:
        Path(out).mkdir(parents=True, exist_ok=True)
    if summary is not None:
        # The summary of a resumed batch (--skip-existing) replaces the one before it.
        check_summary(summary, overwrite=overwrite or skip_existing)
    classes = _model_classes(model) if summary is not None else ()
    cores = os.cpu_count() or 1
    workers = min(jobs, len(plan))
    threads = max(1, cores // workers) if workers > 1 else None
    if dask is not None:
        kind, n = parse_dask(dask)
        if kind == "local":
            threads = max(1, cores // (n or cores))
    options = BuildOptions(
        model=None if model is None else str(model), config=None if config is None else str(config),
        overrides=tuple(set_ or ()), legend=None if legend is None else str(legend), resolution=resolution,
        doors_as_edges=doors_as_edges, overwrite=overwrite, skip_existing=skip_existing, threads=threads,
    )
    tasks = make_tasks(plan, fmt_name, options)
    outcomes = _run(tasks, jobs=workers, dask=dask, client=client, reporter=reporter, quiet=quiet)
    failures = sum(1 for o in outcomes if not o.ok)
    if summary is not None:
        from topomap.batch import summary_csv
        from topomap.io import atomic_write

        atomic_write(summary, summary_csv(outcomes, classes), overwrite=True)
    if len(plan) > 1:
        skipped = sum(1 for o in outcomes if o.status == "skipped")
        also = f", {skipped} skipped (their outputs exist)" if skipped else ""
        reporter.info(f"{len(plan) - failures - skipped} of {len(plan)} maps built{also}")
    if failures:
        raise typer.Exit(1)
    return 0


def _model_classes(model: Path | None) -> tuple[str, ...]:
    """The model's classes (the summary's columns); a bad model fails here, before any work."""
    from topomap.api import load_model

    return tuple(load_model(model).classes)


def _run(tasks, *, jobs: int, dask: str | None, client, reporter: Reporter, quiet: bool) -> list:
    """Run the tasks on the chosen runner, report each map as it finishes, return the
    outcomes in the order of the maps."""
    from topomap import _notice, _warm
    from topomap.batch import run_dask, run_pool, run_serial
    from topomap.cli import resume_collector
    from topomap.cli.progress import ProgressBar, stage_fraction

    n = len(tasks)
    bar = ProgressBar(n, quiet=quiet)
    reporter.bar = bar
    outcomes: list = [None] * n
    done = 0
    last = {"stage": None, "quarter": 0}

    def progress(i: int, stage: str, frac: float) -> None:
        # A cold numba cache: the helper compiles the next stage's kernels (topomap._warm).
        if stage == "classify" and frac >= 1.0:
            _warm.wait("relax")
        elif stage == "relax":
            _warm.wait("graph")
        name = Path(tasks[i].map_path).name
        bar.update(done + stage_fraction(stage, frac), f"{name}: {stage}")
        quarter = int(4 * frac)
        if stage != last["stage"] or (stage == "classify" and quarter > last["quarter"] and frac < 1):
            pct = f" {25 * quarter} %" if stage == "classify" else ""
            reporter.progress(f"{tasks[i].map_path}: {stage}{pct}")
            last["stage"], last["quarter"] = stage, quarter

    if dask is not None:
        results = run_dask(tasks, dask, client=client)
    elif jobs > 1:
        results = run_pool(tasks, jobs=jobs)
    else:
        if _notice.stream is not None:  # the console command (not main() called from Python)
            _notice.start_helper = True  # on a cold cache, compile the later stages in a second process
            if quiet:
                _notice.stream = None  # -q: no "compiling kernels" line either
        results = run_serial(tasks, progress=progress)
    bar.update(0, "starting" if n > 1 else "", force=True)
    try:
        for i, outcome in results:
            resume_collector()  # paused by the console command until the first map is built
            outcomes[i] = outcome
            done += 1
            if outcome.stdout is not None:
                from topomap.io import atomic_write

                atomic_write("-", outcome.stdout)
            if outcome.ok:
                reporter.info(outcome.message())
            else:
                reporter.error(outcome.message())
            bar.update(done, "", force=True)
    finally:
        bar.close()
        reporter.bar = None
    return outcomes
