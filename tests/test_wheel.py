"""The clean install: ``pip wheel .``, what the wheel holds, and a run of the installed wheel
from another folder with nothing read from the source tree (``make wheel-check``).

The fresh venv gets the wheel itself with ``pip install --no-deps``; its third-party
dependencies come from the test venv's site-packages through a ``.pth`` line added after
the install (installing numpy, numba, scipy, ... again takes minutes on this machine). The
test checks that the wheel's declared dependencies are the ones found there, and that every
``topomap`` module the run imports is the wheel's.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PIP = [sys.executable, "-m", "pip"]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([*PIP, "wheel", str(ROOT), "--no-deps", "-w", str(out), "-v"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (whl,) = out.glob("topomap-*.whl")
    return whl, proc.stdout + proc.stderr


def test_wheel_builds_without_deprecation_warnings(wheel):
    _, log = wheel
    bad = [line for line in log.splitlines()
           if "deprecat" in line.lower() or "BuildBackendWarning" in line]
    assert not bad, "\n".join(bad[:10])


def test_wheel_contents(wheel):
    import topomap

    whl, _ = wheel
    assert whl.name == f"topomap-{topomap.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(whl) as z:
        names = set(z.namelist())
        dist = f"topomap-{topomap.__version__}.dist-info"
        meta = z.read(f"{dist}/METADATA").decode()
        entry = z.read(f"{dist}/entry_points.txt").decode()
        shipped_default = z.read("topomap/data/default.yaml")
    for name in ("topomap/__init__.py", "topomap/api.py", "topomap/batch.py", "topomap/cli/build.py",
                 "topomap/data/default_model.json", "topomap/data/default.yaml",
                 "topomap/data/legend.yaml", "topomap/data/legend_ipa.yaml", f"{dist}/licenses/LICENSE"):
        assert name in names, name
    # Only the package: no tests, benchmarks, maps or top-level configs.
    assert all(n.startswith(("topomap/", dist + "/")) for n in names), sorted(names)
    assert shipped_default == (ROOT / "configs" / "default.yaml").read_bytes()
    assert "License-Expression: MIT" in meta
    assert f"Version: {topomap.__version__}" in meta
    assert 'Requires-Dist: dask[distributed]>=2024.1; extra == "dask"' in meta
    assert "topomap = topomap.cli:console_main" in entry


def test_installed_wheel_runs_from_another_folder(wheel, tmp_path):
    import shutil
    import time

    whl, _ = wheel
    # Always the same place, made anew: numba's cache (keyed by the kernels' file paths and
    # times) then serves later runs; the first run on a machine compiles the kernels.
    work = ROOT / "build" / "wheel-check"
    venv = work / "venv"
    shutil.rmtree(venv, ignore_errors=True)
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    subprocess.run([*PIP, "--python", str(py), "install", "-q", "--no-deps", "--no-index", str(whl)],
                   check=True, timeout=300, capture_output=True)
    purelib = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  check=True, capture_output=True, text=True).stdout.strip())
    # Third-party dependencies from the test venv (after the install, so that pip never sees
    # the editable topomap there); a plain path line, so its editable .pth is not run.
    (purelib / "zz_topomap_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    with zipfile.ZipFile(whl) as z:  # the files' times as in the wheel (pip gives "now")
        for info in z.infolist():
            if info.filename.startswith("topomap/") and not info.is_dir():
                t = time.mktime((*info.date_time, 0, 0, -1))
                os.utime(purelib / info.filename, (t, t))
    run = tmp_path / "elsewhere"
    run.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # A persistent numba cache: the wheel's kernels compile once per machine, not per run.
    env["NUMBA_CACHE_DIR"] = str(work / "numba-cache")
    topomap_exe = venv / "bin" / "topomap"

    def sh(*args, **kw):
        return subprocess.run([str(a) for a in args], cwd=run, env=env, capture_output=True, text=True,
                              timeout=900, **kw)

    v = sh(topomap_exe, "--version")
    assert v.returncode == 0 and v.stdout.strip() == f"topomap {whl.name.split('-')[1]}", v.stderr
    # Where every module comes from, the declared dependencies are there, the defaults load.
    probe = sh(py, "-c", (
        "import importlib.metadata as md, sys, topomap\n"
        "from packaging.requirements import Requirement\n"
        "tm = topomap.load_model(); leg = topomap.load_legend('ipa'); cfg = topomap.load_config()\n"
        "import topomap.api, topomap.batch, topomap.cli\n"
        "for m in [m for n, m in sys.modules.items() if n == 'topomap' or n.startswith('topomap.')]:\n"
        "    print('module', m.__file__)\n"
        "for r in md.requires('topomap'):\n"
        "    req = Requirement(r)\n"
        "    if req.marker is None:\n"
        "        print('dep', req.name, req.specifier.contains(md.version(req.name), prereleases=True))\n"
        "print('legend', leg.source, 'relax', cfg.relaxation.iterations, 'classes', tm.classes)\n"
    ))
    assert probe.returncode == 0, probe.stderr[-2000:]
    lines = probe.stdout.splitlines()
    modules = [ln.split(" ", 1)[1] for ln in lines if ln.startswith("module ")]
    assert modules and all(m.startswith(str(purelib)) for m in modules), modules
    deps = [ln for ln in lines if ln.startswith("dep ")]
    import tomllib

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert len(deps) == len(declared) and all(ln.endswith(" True") for ln in deps), deps
    assert "legend ipa legend relax 50" in probe.stdout
    made = sh(topomap_exe, "synth", "-o", ".", "--count", "1", "--seed", "5", "--max-extent-m", "12",
              "--resolution", "0.1", "-q")
    assert made.returncode == 0, made.stderr
    built = sh(topomap_exe, "build", "synth_000.yaml", "-o", "out.json", "--overlay", "out.png",
               "--labels", "labels.png", "--doors-as-edges")
    assert built.returncode == 0, built.stderr
    assert "regions" in built.stderr and (run / "out.png").stat().st_size > 0
    import json

    doc = json.loads((run / "out.json").read_text())
    assert doc["graph"]["settings"]["relaxation"]["iterations"] == 50 and doc["nodes"]
