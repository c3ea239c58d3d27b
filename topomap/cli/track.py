"""``topomap track`` and ``topomap trajectory``: places along a robot's path (DESIGN §9)."""

from __future__ import annotations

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
    load_grid,
)


@app.command()
def track(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="Map image or its YAML.")],
    poses: Annotated[Path, typer.Argument(
        metavar="POSES", help="CSV x,y[,theta] (map frame), a CARMEN log (.clf/.log, .gz too) or a ROS bag "
        "(.bag, .db3, .mcap or a ROS 2 bag folder).")],
    model: ModelOpt = None,
    out: Annotated[Optional[Path], typer.Option("--output", "-o", help="CSV to write (default: stdout).")] = None,
    truth: Annotated[Optional[Path], typer.Option("--truth", help="Labelled map aligned with MAP: report rates.")] = None,
    legend: LegendOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    resolution: ResolutionOpt = None,
    scan_topic: Annotated[Optional[str], typer.Option(
        "--scan-topic", help="ROS bag: the sensor_msgs/LaserScan topic (default: the only one).")] = None,
    pose_topic: Annotated[Optional[str], typer.Option(
        "--pose-topic", help="ROS bag: PoseWithCovarianceStamped, PoseStamped or Odometry topic, or /tf "
        "(default: the only pose topic, else /tf).")] = None,
    quiet: QuietOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """Label each pose with the classifier and filter the labels with the HMM."""
    import numpy as np

    from topomap.config import load_config
    from topomap.errors import LabelError, UsageError
    from topomap.features import compute_features
    from topomap.hmm import read_poses_csv
    from topomap.logs import read_recording, recording_kind, resample_scans
    from topomap.io import atomic_write, check_writable
    from topomap.model import load_model
    from topomap.raycast import cast_scans

    reporter = Reporter(quiet=quiet)
    if out is not None:
        check_writable(out, overwrite=overwrite)
    cfg = load_config(config, set_ or ())
    mdl = load_model(model)
    mdl.check_settings(cfg, where=str(model or "default model"))
    grid = load_grid(map_path, resolution=resolution, config=cfg, reporter=reporter)
    free = grid.free
    n_beams = cfg.scan.n_beams
    kind = recording_kind(poses)
    if kind != "bag" and (scan_topic is not None or pose_topic is not None):
        raise UsageError(f"{poses}: --scan-topic and --pose-topic are for ROS bags, this is not one")
    if kind != "csv":
        log = read_recording(poses, scan_topic=scan_topic, pose_topic=pose_topic,
                             max_pose_gap_s=cfg.track.max_pose_gap_s, map_frame=cfg.track.map_frame)
        for note in log.notes:
            reporter.warn(f"{poses}: {note}")
        scans, covered = resample_scans(log, n_beams)
        # No return and the unseen sector: the model's range cap (what a simulated beam that
        # hits nothing gets).
        ranges = np.minimum(scans, cfg.scan.max_range_m)
        if not covered.all():
            reporter.warn(f"{poses}: the scans ({log.layout.describe()}) cover {100 * covered.mean():.0f} % "
                          "of the 360° the model expects; the rest is taken as max range")
        xy = log.poses[:, :2].copy()
    else:
        xy, _theta = read_poses_csv(poses, free=free, to_cell=grid.world_to_cell)
        rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
        ranges = cast_scans(grid.blocking(unknown_blocks=cfg.map.unknown_blocks_beams), rows, cols,
                            resolution=grid.resolution, n_beams=n_beams, max_range=cfg.scan.max_range_m)
    z = mdl.histogram(compute_features(ranges, spec=mdl.features))
    belief = mdl.hmm_belief(z, xy, cfg.hmm)
    raw = np.argmax(z, axis=1)
    filt = np.argmax(belief, axis=1)
    classes = mdl.classes
    lines = ["x,y,raw_label,hmm_label," + ",".join(f"p_{c}" for c in classes)]
    for i in range(len(xy)):
        probs = ",".join(f"{v:.6f}" for v in belief[i])
        lines.append(f"{xy[i, 0]:.4f},{xy[i, 1]:.4f},{classes[raw[i]]},{classes[filt[i]]},{probs}")
    data = ("\n".join(lines) + "\n").encode()
    if truth is not None:
        from topomap.legend import load_legend
        from topomap.training import read_labelled_map

        leg = load_legend(legend)
        if leg.classes != classes:
            raise LabelError(f"{leg.source}: legend classes {list(leg.classes)} differ from the model's {list(classes)}")
        lab = read_labelled_map(truth, leg, resolution=grid.resolution)
        if lab.labels.shape != free.shape:
            raise LabelError(f"{truth}: size differs from the map {map_path}")
        rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
        inside = grid.contains(rows, cols)
        t = np.full(len(xy), -1)
        t[inside] = lab.labels[rows[inside], cols[inside]]
        ok = t >= 0
        if not ok.any():
            raise LabelError(f"{truth}: no pose lies on a labelled cell")
        reporter.info(f"{ok.sum()} poses with truth: raw {100 * np.mean(raw[ok] == t[ok]):.2f} %, "
                      f"HMM {100 * np.mean(filt[ok] == t[ok]):.2f} %")
    atomic_write(out if out is not None else "-", data, overwrite=overwrite)


@app.command()
def trajectory(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="Map image or its YAML.")],
    out: Annotated[Path, typer.Option("--output", "-o", help="Pose CSV to write (x,y,theta); - for stdout.")],
    length_m: Annotated[float, typer.Option("--length-m", help="Length of the walk (m).", min=0.01)] = 200.0,
    seed: Annotated[int, typer.Option("--seed", help="Random seed.", min=0)] = 0,
    resolution: ResolutionOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    quiet: QuietOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """A random walk through free space with 20–50 cm steps."""
    import numpy as np

    from topomap.config import load_config
    from topomap.hmm import random_trajectory, write_poses_csv
    from topomap.io import atomic_write, check_writable

    reporter = Reporter(quiet=quiet)
    check_writable(out, overwrite=overwrite)
    cfg = load_config(config, set_ or ())
    grid = load_grid(map_path, resolution=resolution, config=cfg, reporter=reporter)
    xy = random_trajectory(grid.free, resolution=grid.resolution, to_world=grid.cell_to_world, length_m=length_m,
                           step_min_m=cfg.training.hmm_step_min_m, step_max_m=cfg.training.hmm_step_max_m,
                           rng=np.random.default_rng(seed))
    atomic_write(out, write_poses_csv(xy).encode(), overwrite=overwrite)
    reporter.info(f"wrote {len(xy)} poses to {out}")
