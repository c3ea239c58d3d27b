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


def _laser_text(log) -> str:
    import math

    lay = log.layout
    return (f"{math.degrees((lay.n_beams - 1) * lay.angular_resolution):.4g}° laser, {lay.n_beams} beams at "
            f"{math.degrees(lay.angular_resolution):.4g}°")


def _covers(log, sensor) -> bool:
    """True when the log's laser records every beam of ``sensor`` (within one step)."""
    import numpy as np

    lay = log.layout
    _, covered = sensor.read_scans(np.zeros((1, lay.n_beams)), start_rad=lay.start_angle,
                                   step_rad=lay.angular_resolution, no_return_m=np.inf)
    return bool(covered.all())


def _pick_model(model, log, complete, reporter):
    """(model, name for messages): --model, or the shipped model that serves the scans: the
    default model for scans cast in MAP (a poses CSV), the real-laser 360° model for recorded
    360° scans or scans completed from MAP, else the shipped model for the log's laser."""
    from topomap.model import SHIPPED_NAMES, load_model, load_shipped_model

    if model is not None:
        return load_model(model), str(model)
    if log is None:
        return load_model(None), SHIPPED_NAMES["360"]
    first = load_shipped_model("laser")
    if complete or _covers(log, first.sensor):
        return first, SHIPPED_NAMES["laser"]
    m180 = load_shipped_model("180")
    if _covers(log, m180.sensor):
        reporter.info(f"{log.source}: a {_laser_text(log)}; using the shipped 180° front-laser model")
        return m180, "shipped 180° model"
    from topomap.errors import ModelError

    raise ModelError(
        f"{log.source}: no shipped model serves a {_laser_text(log)} (they are made for a "
        f"{first.sensor.describe()} and a {m180.sensor.describe()}); drop --no-complete-from-map or give --model"
    )


def _travel_headings(xy):
    """Radians: the direction to the next pose (the previous one's at the end; 0 if no move)."""
    import numpy as np

    d = np.diff(xy, axis=0)
    if len(d) == 0:
        return np.zeros(len(xy))
    d = np.vstack([d, d[-1:]])
    return np.arctan2(d[:, 1], d[:, 0])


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
    complete_from_map: Annotated[bool, typer.Option(
        "--complete-from-map/--no-complete-from-map",
        help="Fill the directions a partial laser did not see by ray casting in MAP from each pose "
             "(the poses are in MAP's frame), so that the 360° model applies (default: it scored higher "
             "on the real Freiburg 079 log). --no-complete-from-map: use the recorded beams only, with a "
             "model made for that laser (the shipped 180° model for a 180° front laser).")] = True,
    quiet: QuietOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """Label each pose with the classifier and filter the labels with the HMM.

    Recorded scans are read onto the beams of the model's sensor; beams the laser did not
    record are cast in MAP (--complete-from-map, the default). Without --model: for a poses CSV
    (scans cast in MAP) the default model; for recorded scans the shipped real-laser 360° model
    (trained with range noise, dropouts and short returns), or with --no-complete-from-map the
    shipped model that serves the recording's laser (a 180° front laser: the 180° model)."""
    import numpy as np

    from topomap.config import load_config
    from topomap.errors import LabelError, UsageError
    from topomap.features import compute_features
    from topomap.hmm import read_poses_csv
    from topomap.logs import read_recording, recording_kind
    from topomap.io import atomic_write, check_writable

    reporter = Reporter(quiet=quiet)
    if out is not None:
        check_writable(out, overwrite=overwrite)
    cfg0 = load_config(config, set_ or ())  # settings errors first, before any work
    kind = recording_kind(poses)
    if kind != "bag" and (scan_topic is not None or pose_topic is not None):
        raise UsageError(f"{poses}: --scan-topic and --pose-topic are for ROS bags, this is not one")
    log = None
    if kind != "csv":
        log = read_recording(poses, scan_topic=scan_topic, pose_topic=pose_topic,
                             max_pose_gap_s=cfg0.track.max_pose_gap_s, map_frame=cfg0.track.map_frame)
        for note in log.notes:
            reporter.warn(f"{poses}: {note}")
    mdl, where = _pick_model(model, log, complete_from_map, reporter)
    # The model's sensor is the default; settings given explicitly must agree with it.
    sensor = mdl.sensor
    cfg = load_config(config, [f"scan.n_beams={sensor.n_cast}", f"scan.max_range_m={sensor.max_range_m!r}",
                               f"sensor.fov_deg={sensor.fov_deg!r}", f"sensor.beam_order={sensor.beam_order}",
                               *(set_ or ())])
    mdl.check_settings(cfg, where=where)
    grid = load_grid(map_path, resolution=resolution, config=cfg, reporter=reporter)
    free = grid.free
    blocking = grid.blocking(unknown_blocks=cfg.map.unknown_blocks_beams)
    if log is not None:
        from topomap.sensor import recorded_scans

        ranges, covered = recorded_scans(log, sensor, grid=grid, complete=complete_from_map,
                                         unknown_blocks=cfg.map.unknown_blocks_beams, no_return=cfg.track.no_return)
        if covered < 1.0 and not complete_from_map:
            from topomap.errors import ModelError

            raise ModelError(
                f"{poses}: recorded with a {_laser_text(log)}, which covers {100 * covered:.0f} % of the beams "
                f"of {where} (made for a {sensor.describe()}); drop --no-complete-from-map to cast the rest "
                "in MAP, or give a model made for that laser"
            )
        xy = log.poses[:, :2].copy()
    else:
        xy, theta = read_poses_csv(poses, free=free, to_cell=grid.world_to_cell)
        rows, cols = grid.world_to_cell(xy[:, 0], xy[:, 1])
        if sensor.full:
            from topomap.raycast import cast_scans

            ranges = cast_scans(blocking, rows, cols, resolution=grid.resolution, n_beams=sensor.n_beams,
                                max_range=sensor.max_range_m)
        else:  # a front laser looks along theta, or along the direction of travel without one
            if theta is None:
                theta = _travel_headings(xy)
            ranges = sensor.cast(blocking, rows, cols, theta - grid.origin[2], resolution=grid.resolution)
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
