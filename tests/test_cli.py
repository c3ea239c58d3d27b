"""The command line: exit codes, one-line errors, JSON outputs (through ``topomap.cli.main``)."""

import json

import numpy as np
import pytest

from topomap.cli import main
from topomap.grid import FREE, OCCUPIED, UNKNOWN, save_map


@pytest.fixture
def room_map(tmp_path):
    """A 4 m × 3 m room at 0.1 m (40 × 30 free cells) inside a 1-cell wall, unknown outside."""
    state = np.full((34, 44), UNKNOWN, dtype=np.uint8)
    state[1:33, 1:43] = OCCUPIED
    state[2:32, 2:42] = FREE
    path = tmp_path / "room.pgm"
    save_map(state, path, resolution=0.1, origin=(-1.0, 2.0, 0.0))
    return tmp_path / "room.yaml"


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_info_text_and_json(room_map, capsys):
    code, out, err = run(["info", room_map], capsys)
    assert code == 0, err
    assert "44 × 34 cells" in out and "free        1200 cells" in out
    assert "free area   12.00 m²" in out
    code, out, _ = run(["info", room_map, "--json"], capsys)
    s = json.loads(out)
    assert (s["n_free"], s["n_occupied"], s["n_unknown"]) == (1200, 32 * 42 - 1200, 34 * 44 - 32 * 42)


def test_info_image_without_yaml_says_what_it_assumed(tmp_path, capsys):
    from PIL import Image

    img = np.full((5, 6), 254, dtype=np.uint8)
    Image.fromarray(img).save(tmp_path / "plain.png")
    code, out, err = run(["info", tmp_path / "plain.png"], capsys)
    assert code == 0
    assert "assumed resolution 0.05 m" in err
    assert "resolution  0.05 m/cell  (default)" in out
    code, out, err = run(["info", tmp_path / "plain.png", "--resolution", "0.2"], capsys)
    assert "resolution  0.2 m/cell\n" in out and "assumed resolution" not in err


def test_scan_json_at_room_centre(room_map, capsys):
    # Room spans x in [-0.8, 3.2], y in [2.2, 5.2]; the cell containing (1.2, 3.7) has its
    # centre at (1.25, 3.75): walls at 2.05 m (+x), 1.45 m (+y), 2.05 m (−x), 1.55 m (−y).
    code, out, err = run(["scan", room_map, "--at", "1.2,3.7", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"x", "y", "n_beams", "max_range", "ranges"}
    assert doc["n_beams"] == 360 and doc["max_range"] == 30.0 and len(doc["ranges"]) == 360
    assert doc["x"] == pytest.approx(1.25) and doc["y"] == pytest.approx(3.75)
    r = doc["ranges"]
    assert r[0] == pytest.approx(1.95, abs=1e-6)
    assert r[90] == pytest.approx(1.45, abs=1e-6)
    assert r[180] == pytest.approx(2.05, abs=1e-6)
    assert r[270] == pytest.approx(1.55, abs=1e-6)


def test_scan_sees_what_build_sees(room_map, tmp_path, capsys):
    """A 0.2 m chair 0.35 m east of the point's cell centre: the scan build casts passes through it
    (map.clutter_max_diameter_m), so `topomap scan` does too; with the setting 0 it stops there."""
    from topomap.grid import load_map

    state = np.asarray(load_map(room_map).state).copy()
    state[16:18, 26:28] = OCCUPIED  # rows 16-17, cols 26-27: x 1.6-1.8 m, y 3.6-3.8 m (the point's row is 16)
    save_map(state, tmp_path / "chair.pgm", resolution=0.1, origin=(-1.0, 2.0, 0.0))
    code, out, err = run(["scan", tmp_path / "chair.yaml", "--at", "1.2,3.7", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["ranges"][0] == pytest.approx(1.95, abs=1e-6)  # the wall, through the chair
    code, out, err = run(["scan", tmp_path / "chair.yaml", "--at", "1.2,3.7", "--json",
                          "--set", "map.clutter_max_diameter_m=0"], capsys)
    assert code == 0, err
    assert json.loads(out)["ranges"][0] == pytest.approx(0.35, abs=1e-6)  # the chair's near side, x = 1.6


def test_scan_settings_apply(room_map, capsys):
    code, out, _ = run(["scan", room_map, "--at", "1.2,3.7", "--json", "--set", "scan.n_beams=90",
                        "--set", "scan.max_range_m=1.5"], capsys)
    doc = json.loads(out)
    assert doc["n_beams"] == 90 and len(doc["ranges"]) == 90 and max(doc["ranges"]) == pytest.approx(1.5)


def test_features_json_names_values(room_map, capsys):
    code, out, err = run(["features", room_map, "--at", "1.2,3.7", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc["names"]) == len(doc["values"]) == len(set(doc["names"]))
    values = dict(zip(doc["names"], doc["values"]))
    assert values["area"] == pytest.approx(4.0 * 3.0, rel=0.02)


@pytest.mark.parametrize(
    "argv, code, message",
    [
        (["scan", "{map}", "--at", "-0.95,2.05", "--json"], 1, r"is in cell \(row 33, col 0\), which is not free"),
        (["scan", "{map}", "--at", "100,100"], 1, r"point \(100, 100\) is outside the map"),
        (["scan", "{map}", "--at", "1;2"], 2, r"--at '1;2': expected X,Y"),
        (["scan", "{map}"], 2, r"Missing option '--at'"),
        (["info", "{dir}/missing.pgm"], 1, r"missing.pgm"),
        (["info", "{map}", "--set", "scan.n_beams=0"], 2, r"scan.n_beams must be > 0"),
        (["info", "{map}", "--bogus"], 2, r"No such option: --bogus"),
        (["frobnicate"], 2, r"No such command 'frobnicate'"),
    ],
)
def test_errors_are_one_line(room_map, capsys, argv, code, message):
    import re

    argv = [a.format(map=room_map, dir=room_map.parent) for a in argv]
    got, out, err = run(argv, capsys)
    assert got == code
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.search(message, lines[0]), lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("quiet, verbose", [(False, True), (False, False), (True, False)])
def test_verbose_shows_topomap_detail_not_other_libraries(capsys, quiet, verbose):
    import logging

    from topomap.cli.options import Reporter

    Reporter(quiet=quiet, verbose=verbose)
    logging.getLogger("PIL.PngImagePlugin").debug("STREAM b'IHDR' 16 13")
    logging.getLogger("numba.core").info("compiling")
    logging.getLogger("topomap.regions").debug("own detail")
    logging.getLogger("topomap.grid").warning("own warning")
    logging.getLogger("PIL.Image").warning("library warning")
    err = capsys.readouterr().err
    assert "STREAM" not in err and "compiling" not in err
    assert ("own detail" in err) == verbose
    assert ("topomap: warning: own warning" in err) == (not quiet)
    assert ("library warning" in err) == (not quiet)
    logging.basicConfig(level=logging.WARNING, force=True)
    logging.getLogger("topomap").setLevel(logging.NOTSET)


def test_evaluate_segments_reports_recall_precision_mcc_and_iou(tmp_path, capsys):
    from PIL import Image

    from topomap.render import png_bytes, render_segments

    gt = np.zeros((40, 61), np.uint8)
    gt[10:30, 0:30] = 255
    gt[10:30, 31:61] = 255
    seg = np.zeros(gt.shape, np.int32)
    seg[10:20, 0:30] = 1     # room A split in two halves
    seg[20:30, 0:30] = 2
    seg[10:30, 31:61] = 300  # room B whole (an id above 255: the PNG is 16-bit)
    (tmp_path / "segs.png").write_bytes(png_bytes(render_segments(seg)))
    Image.fromarray(gt).save(tmp_path / "gt.png")
    code, out, err = run(["evaluate", "segments", tmp_path / "segs.png", tmp_path / "gt.png", "--json"], capsys)
    assert code == 0, err
    s = json.loads(out)
    assert (s["recall"], s["precision"]) == pytest.approx((75.0, 100.0))
    assert s["mcc"] == pytest.approx((1 + 1 / np.sqrt(3)) / 3)
    assert (s["room_iou"], s["segment_iou"]) == pytest.approx((75.0, 200 / 3))
    code, out, err = run(["evaluate", "segments", tmp_path / "segs.png", tmp_path / "gt.png"], capsys)
    assert code == 0, err
    assert "MCC 0.526" in out and "IoU rooms 75.0% segments 66.7%" in out


def test_compile_settings_sets_llvm_level_two_unless_the_user_chose_one():
    from topomap.cli import compile_settings

    env: dict[str, str] = {}
    compile_settings(env)
    assert env == {"NUMBA_OPT": "2"}
    env = {"NUMBA_OPT": "3", "X": "y"}
    compile_settings(env)
    assert env == {"NUMBA_OPT": "3", "X": "y"}


_CONSOLE = (
    "import atexit, sys, threading, time\n"
    "from pathlib import Path\n"
    "marker = Path(sys.argv.pop(1))\n"
    "atexit.register(lambda: (marker.parent / 'atexit').write_text('ran'))\n"
    "# run by the interpreter's own shutdown (before atexit), which exit_now skips\n"
    "threading._register_atexit(lambda: (marker.parent / 'shutdown').write_text('ran'))\n"
    "import topomap.cli as cli\n"
    "returned, real = threading.Event(), cli.main\n"
    "def main(argv=None):\n"
    "    try:\n"
    "        return real(argv)\n"
    "    finally:\n"
    "        returned.set()\n"
    "cli.main = main\n"
    "if sys.argv.pop(1) == 'thread':  # another library's thread, still working when main() returns\n"
    "    threading.Thread(target=lambda: (returned.wait(), time.sleep(1.0),\n"
    "                                     (marker.parent / 'thread').write_text('done'))).start()\n"
    "from topomap.cli import console_main\n"
    "sys.argv[0] = 'topomap'\n"
    "console_main()\n"
)


@pytest.mark.parametrize("thread", ["none", "thread"])
def test_console_command_exits_without_the_teardown(room_map, tmp_path, thread):
    # topomap.cli.exit_now: stdout complete, atexit handlers run, the interpreter's teardown
    # skipped; with a non-daemon thread of someone else's still running, the usual exit.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _CONSOLE, str(tmp_path / "m"), thread, "info", str(room_map),
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["n_free"] == 1200
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").exists() == (thread == "thread")
    assert (tmp_path / "shutdown").exists() == (thread == "thread")
    bad = subprocess.run([sys.executable, "-c", _CONSOLE, str(tmp_path / "m"), "none", "info",
                          str(tmp_path / "missing.yaml")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and bad.stdout == ""
    assert bad.stderr.strip().splitlines() == [f"topomap: error: {tmp_path / 'missing.yaml'}: does not exist"]


_COLLECTOR = (
    "import atexit, gc, sys\n"
    "import topomap.api as api\n"
    "seen = []\n"
    "real = api.build_loaded\n"
    "def build_loaded(*a, **k):\n"
    "    seen.append(gc.isenabled())\n"
    "    return real(*a, **k)\n"
    "api.build_loaded = build_loaded\n"
    "atexit.register(lambda: print('collector', seen, gc.isenabled(), gc.get_freeze_count() > 0, file=sys.stderr))\n"
    "from topomap.cli import console_main\n"
    "sys.argv[0] = 'topomap'\n"
    "console_main()\n"
)


def test_console_build_pauses_the_collector_for_its_first_map_only(room_map, tmp_path):
    # topomap.cli.pause_collector / resume_collector: paused from the start to the first map's
    # outcome of a build, resumed (with the objects alive then frozen) for the maps after it and
    # at the start of any other command; main() called from Python leaves the collector alone.
    import shutil
    import subprocess
    import sys

    other = tmp_path / "other"
    other.mkdir()
    for f in room_map.parent.glob("room.*"):
        shutil.copy(f, other / f.name)
    (other / "room.yaml").rename(other / "room2.yaml")
    argv = [sys.executable, "-c", _COLLECTOR, "build", str(room_map), str(other / "room2.yaml"), "-o",
            str(tmp_path / "out")]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stderr.strip().splitlines()[-1] == "collector [False, True] True True"
    out = subprocess.run([sys.executable, "-c", _COLLECTOR, "info", str(room_map)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr.strip().splitlines()[-1] == "collector [] True True"


def test_console_command_sets_one_blas_thread_unless_given(room_map, tmp_path):
    # topomap.cli.blas_settings: before numpy is imported (OpenBLAS reads it at load), and a
    # user's own value stays.
    import os
    import subprocess
    import sys

    code = ("import atexit, os, sys\n"
            "from topomap.cli import console_main\n"
            "assert 'numpy' not in sys.modules\n"
            "atexit.register(lambda: print('blas', os.environ.get('OPENBLAS_NUM_THREADS'), file=sys.stderr))\n"
            "sys.argv[0] = 'topomap'\n"
            "console_main()\n")
    for given, want in ((None, "1"), ("2", "2")):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
        if given:
            env["OPENBLAS_NUM_THREADS"] = given
        out = subprocess.run([sys.executable, "-c", code, "info", str(room_map)], capture_output=True, text=True,
                             timeout=120, env=env)
        assert out.returncode == 0, out.stderr
        assert out.stderr.strip().splitlines()[-1] == f"blas {want}"


def test_first_compile_resumes_the_collector(monkeypatch):
    # A cold numba cache: topomap._notice.compiling (the first compile of a topomap kernel)
    # calls on_compile, which the console command sets to resume_collector (compiling makes
    # cyclic garbage: the demo's cold build peaked at 426 MB with the collector paused).
    import gc
    import io

    import topomap.cli as cli
    from topomap import _notice

    calls = []
    monkeypatch.setattr(_notice, "stream", io.StringIO())
    monkeypatch.setattr(_notice, "start_helper", False)
    monkeypatch.setattr(_notice, "_said", False)
    monkeypatch.setattr(_notice, "on_compile", lambda: calls.append(gc.isenabled()) or cli.resume_collector())
    monkeypatch.setattr(cli, "_collector_paused", False)
    was = gc.isenabled()
    try:
        cli.pause_collector()
        assert not gc.isenabled()
        _notice.compiling()
        _notice.compiling()  # once per process
        assert calls == [False] and gc.isenabled()
        assert _notice.stream.getvalue() == _notice.MESSAGE + "\n"
    finally:
        gc.unfreeze()
        (gc.enable if was else gc.disable)()
