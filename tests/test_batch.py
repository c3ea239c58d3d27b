"""Batches (issue 18, part 3) on this machine: the summary, --skip-existing, failing maps,
the progress bar (through a real pseudo-terminal), -j, and --dask without Dask installed.
The Dask runs themselves are in test_dask.py."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from topomap.cli import main
from topomap.graph import read_graphml


@pytest.fixture(scope="module")
def batch_maps(building_dir, tmp_path_factory) -> dict[str, Path]:
    """The two small buildings and a map whose image is garbage (in its own folder)."""
    d = tmp_path_factory.mktemp("batchmaps")
    for stem in ("synth_000", "synth_001"):
        for suffix in (".yaml", ".pgm"):
            shutil.copy(building_dir / f"{stem}{suffix}", d / f"{stem}{suffix}")
    (d / "broken.pgm").write_bytes(b"P5\n10 10\n255\n" + b"\x00" * 7)  # truncated pixel data
    (d / "broken.yaml").write_text("image: broken.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
                                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return {"a": d / "synth_000.yaml", "b": d / "synth_001.yaml", "broken": d / "broken.yaml"}


def _outputs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_summary_failing_map_and_the_rest_done(batch_maps, tiny_model_path, tmp_path, capsys):
    out = tmp_path / "out"
    pics = tmp_path / "pics"
    pics.mkdir()
    summary = out / "summary.csv"
    code = main(["build", str(batch_maps["a"]), str(batch_maps["broken"]), str(batch_maps["b"]),
                 "--model", str(tiny_model_path), "-o", str(out), "--overlay", str(pics),
                 "--summary", str(summary)])
    err = capsys.readouterr().err
    assert code == 1
    bad = [ln for ln in err.splitlines() if "error" in ln]
    assert len(bad) == 1 and "broken.pgm" in bad[0] and "truncated" in bad[0], err
    assert "2 of 3 maps built" in err
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv", "synth_000.graphml", "synth_001.graphml"]
    assert sorted(p.name for p in pics.iterdir()) == ["synth_000_overlay.png", "synth_001_overlay.png"]
    rows = list(csv.DictReader(summary.open()))
    assert [r["map"] for r in rows] == [str(batch_maps[k]) for k in ("a", "broken", "b")]
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "truncated" in rows[1]["error"] and rows[1]["regions"] == "" and rows[1]["overlay"]
    for r in (rows[0], rows[2]):
        G = read_graphml(Path(r["graph"]).read_bytes())
        labels = [d["label"] for _, d in G.nodes(data=True)]
        for c in ("room", "corridor", "doorway"):
            assert int(r[f"regions_{c}"]) == labels.count(c)
        assert int(r["regions"]) == G.number_of_nodes() and int(r["edges"]) == G.number_of_edges()
        assert float(r["seconds"]) > 0 and r["error"] == "" and Path(r["overlay"]).exists()
    # The summary is a file like the others: never replaced without --overwrite.
    before = summary.read_bytes()
    assert main(["build", str(batch_maps["a"]), "--model", str(tiny_model_path), "-o", str(tmp_path / "x"),
                 "--summary", str(summary)]) == 1
    assert "summary.csv: exists; pass --overwrite" in capsys.readouterr().err
    assert summary.read_bytes() == before and not (tmp_path / "x").exists()


def test_skip_existing_resumes_a_batch(batch_maps, tiny_model_path, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    maps = [str(batch_maps["a"]), str(batch_maps["b"])]
    base = ["build", *maps, "--model", str(tiny_model_path), "-o", str(out), "--segments", str(out), "-q"]
    assert main(base) == 0
    first = _outputs(out)
    assert len(first) == 4
    # An interrupted batch: one map's graph is missing, the other map is complete.
    (out / "synth_001.graphml").unlink()
    kept = (out / "synth_000.graphml").stat().st_mtime_ns
    assert main(base) == 1  # without --skip-existing the existing outputs are an error
    assert "synth_000.graphml: exists; pass --overwrite" in capsys.readouterr().err
    assert main([*base[:-1], "--skip-existing", "--summary", str(out / "s.csv")]) == 0
    err = capsys.readouterr().err
    assert "synth_000.yaml: skipped, its outputs exist" in err and "1 of 2 maps built, 1 skipped" in err
    assert _outputs(out) | {} == first | {"s.csv": (out / "s.csv").read_bytes()}
    assert (out / "synth_000.graphml").stat().st_mtime_ns == kept
    rows = list(csv.DictReader((out / "s.csv").open()))
    assert [r["status"] for r in rows] == ["skipped", "ok"]
    # A resumed batch replaces its own summary.
    assert main([*base, "--skip-existing", "--summary", str(out / "s.csv")]) == 0
    assert [r["status"] for r in csv.DictReader((out / "s.csv").open())] == ["skipped", "skipped"]


def test_pool_gives_the_bytes_of_one_at_a_time(batch_maps, tiny_model_path, tmp_path, capsys):
    maps = [str(batch_maps["a"]), str(batch_maps["b"])]
    runs = {}
    for name, extra in (("serial", []), ("pool", ["-j", "2"])):
        out = tmp_path / name
        out.mkdir()
        assert main(["build", *maps, "--model", str(tiny_model_path), "-o", str(out), "--overlay", str(out),
                     "--doors-as-edges", "-q", *extra]) == 0
        runs[name] = _outputs(out)
    assert runs["serial"] == runs["pool"] and len(runs["serial"]) == 4


def _run_on_pty(argv: list[str], cwd: Path) -> tuple[int, str]:
    """Run the CLI with stderr on a real pseudo-terminal; return (exit code, what it showed)."""
    import pty

    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-c", "import sys; from topomap.cli import main; "
                                 "sys.exit(main(sys.argv[1:]))", *argv], cwd=cwd, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        code = proc.wait(timeout=600)
    finally:
        os.close(master)
    return code, b"".join(chunks).decode("utf-8", "replace")


def test_progress_bar_on_a_terminal_only(batch_maps, tiny_model_path, tmp_path):
    maps = [str(batch_maps["a"]), str(batch_maps["b"])]
    base = ["build", *maps, "--model", str(tiny_model_path), "--overwrite"]
    code, shown = _run_on_pty([*base, "-o", str(tmp_path / "tty")], tmp_path)
    assert code == 0, shown
    assert "\r\x1b[K" in shown and "topomap: [" in shown and "/2 maps" in shown, shown
    assert "synth_001.yaml: classify" in shown  # the map being built and its stage
    assert "2 of 2 maps built" in shown
    one = ["build", maps[0], "--model", str(tiny_model_path)]
    code, shown = _run_on_pty([*one, "-o", str(tmp_path / "quiet.json"), "-q"], tmp_path)
    assert code == 0 and shown == "", shown
    piped = subprocess.run([sys.executable, "-m", "topomap", *one, "-o", str(tmp_path / "pipe.json")],
                           cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert piped.returncode == 0, piped.stderr
    assert "\r" not in piped.stderr and "topomap: [" not in piped.stderr
    assert piped.stderr.startswith("topomap: ") and "regions" in piped.stderr


def test_dask_option_without_dask_says_how_to_install(batch_maps, tiny_model_path, tmp_path):
    # Python's own way to make an import fail: a None entry in sys.modules.
    code = ("import sys; sys.modules['distributed'] = None; from topomap.cli import main; "
            "sys.exit(main(sys.argv[1:]))")
    out = subprocess.run([sys.executable, "-c", code, "build", str(batch_maps["a"]), "--model",
                          str(tiny_model_path), "-o", str(tmp_path / "out"), "--dask", "local:2"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == ("topomap: error: --dask needs dask and distributed, which are not "
                                  "installed: pip install 'topomap[dask]'")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["--dask", "local:0"], r"--dask local:0: expected local or local:N with N >= 1 workers"),
    (["--dask", "myhost"], r"--dask myhost: expected a scheduler address like tcp://host:8786"),
    (["--dask", "local", "-j", "2"], r"--dask and -j: choose one"),
    (["--skip-existing", "--overwrite"], r"--overwrite and --skip-existing: choose one"),
])
def test_batch_usage_errors(batch_maps, argv, message, tmp_path, capsys):
    import re

    assert main(["build", str(batch_maps["a"]), "-o", str(tmp_path / "g.json"), *argv]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "g.json").exists()
