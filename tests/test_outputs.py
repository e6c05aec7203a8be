"""Outputs written safely and models checked where they enter: folder names, the output lock, write failures,
the physical mass-matrix check, warnings on the batch's page.
"""

from __future__ import annotations

import csv
import glob
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.output_dirs import (MAX_FOLDER_BYTES, OutputError, claim_output_dir, folder_name, release_output_dir,
                               safe_text)

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("label, expected", [
    ("pdplus_prototype3", "pdplus_prototype3"),        # safe and short: unchanged
    ("seed-0_model-complete", "seed-0_model-complete"),
    ("../../x", None), ("/tmp/x", None), (".", None), ("..", None), ("a b", None), ("a\u200bb", None),
    ("a\u2028b", None), ("\x85", None), ("\U0001F600" * 100, None), ("n" * 101, None), (".hidden", None),
])
def test_folder_names_are_one_safe_bounded_folder(label, expected):
    name = folder_name(label)
    if expected is not None:
        assert name == expected
        return
    assert name not in (".", "..") and "/" not in name and "\\" not in name and not name.startswith(".")
    assert len(name.encode()) <= MAX_FOLDER_BYTES
    assert all(c.isalnum() or c in "._+-=,@" for c in name), name
    assert re.search(r"-[0-9a-f]{10}$", name)  # a changed label carries its hash: two labels, two folders
    assert folder_name(label) == name  # the same label, the same folder


def test_folder_names_of_different_labels_differ():
    assert folder_name("a/b") != folder_name("a_b") != folder_name("a b")
    assert folder_name("n" * 200) != folder_name("n" * 201)


@pytest.mark.parametrize("text, shown", [("ok", "ok"), ("a\x1b[2Jb", "a\\x1b[2Jb"), ("a\u202eb", "a\\u202eb"),
                                         ("a\u2028b", "a\\u2028b"), ("caf\u00e9", "caf\u00e9")])
def test_names_are_escaped_when_printed(text, shown):
    assert safe_text(text) == shown


def test_a_folder_claimed_twice_by_one_process_is_one_claim(tmp_path):
    d = tmp_path / "out"
    assert claim_output_dir(d) == d
    assert claim_output_dir(d) == d  # a study's batch inside its own folder
    code = ("import sys; from workbench.output_dirs import claim_output_dir, OutputError\n"
            "try:\n    claim_output_dir(sys.argv[1])\nexcept OutputError as e:\n    print(e); sys.exit(2)\n")
    p = subprocess.run([sys.executable, "-c", code, str(d)], capture_output=True, text=True)
    assert p.returncode == 2 and f"pid {os.getpid()}" in p.stdout, p.stdout + p.stderr
    release_output_dir(d)
    p = subprocess.run([sys.executable, "-c", code, str(d)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_long_run_ids_are_bounded_with_a_hash(tmp_path):
    """Three long axis names would make a run id beyond 255 bytes: it is cut and given a hash suffix."""
    from workbench.batch.matrix import load_matrix

    (tmp_path / "s.toml").write_text('stop = 1.0\nstep = 0.1\n[fmus.w]\nfmu = "trajectory"\n')
    axes = "".join(f'[axes.{"a" * 60}{k}]\nkey = "{key}"\nvalues = [1, 2]\n'
                   for k, key in enumerate(("seed", "stop", "record_every")))
    (tmp_path / "m.toml").write_text('scenario = "s.toml"\n' + axes)
    runs = load_matrix(tmp_path / "m.toml").runs
    ids = [r.run_id for r in runs]
    assert len(set(ids)) == len(ids) == 8
    assert all(len(i.encode()) <= 100 and re.search(r"-[0-9a-f]{10}$", i) for i in ids), ids


# -- the physical check of a model's mass matrix, J included --------------------------------------------

MODEL_FILES = sorted(glob.glob(str(ROOT / "models" / "identified" / "*" / "*.toml")))


@pytest.mark.parametrize("path", MODEL_FILES, ids=[Path(p).parent.name + "/" + Path(p).name for p in MODEL_FILES])
def test_committed_models_are_positive_definite_with_j(path):
    """The committed models run: their M(q), J included, is positive definite at every sampled pose."""
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.physical import mass_matrix_check, model_geometry

    model = load_model(path)
    check = mass_matrix_check(model, model_geometry(model))
    assert check.positive_definite, check.describe()
    assert check.least_eigenvalue > 100.0  # J = 222.75 kg per slider dominates


def _indefinite(path: Path, allow: bool) -> Path:
    text = (ROOT / "models" / "identified" / "prototype1" / "complete.toml").read_text()
    i = text.index("[parameters.b01]")
    j = text.index("value = ", i)
    text = text[:j] + "value = -1000.0" + text[text.index("\n", j):]
    path.write_text(("allow_nonphysical = true\n" if allow else "") + text)
    return path


def test_an_indefinite_model_is_refused_with_its_eigenvalue_and_pose(tmp_path):
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.physical import model_geometry, physical_problem

    model = load_model(_indefinite(tmp_path / "m.toml", allow=False))
    problem, check = physical_problem(model, model_geometry(model))
    assert check.least_eigenvalue < 0 and problem is not None
    assert f"least eigenvalue {check.least_eigenvalue:.6g} kg at the pose z=" in problem
    # the check's pose is where the eigenvalue is: recomputed there, the same number
    from workbench.robot.kinematics import inverse_kinematics

    q = inverse_kinematics(model_geometry(model), *[np.array([x]) for x in check.pose]).q
    least = np.linalg.eigvalsh(model.mass_matrix(model_geometry(model), q))[0, 0]
    assert_allclose(least, check.least_eigenvalue, rtol=1e-9)  # the same arithmetic, rounding only


def test_allow_nonphysical_runs_with_the_finding_in_the_summary(tmp_path):
    from dataclasses import replace

    from workbench.cosim.result_files import model_warnings
    from workbench.cosim.scenario_types import FMUSpec, Scenario
    from workbench.robot.dynamic_model import load_model, save_model
    from workbench.robot.physical import allow_if_nonphysical, model_geometry, physical_problem

    path = _indefinite(tmp_path / "m.toml", allow=True)
    model = load_model(path)
    assert model.allow_nonphysical and physical_problem(model, model_geometry(model))[0] is None
    sc = Scenario(path=tmp_path / "s.toml", name="s", start=0.0, stop=1.0, step=0.1, algorithm="jacobi", seed=0,
                  fmus=(FMUSpec("ctrl", "controller", True, (("model", str(path)),), 0.0, ()),), connections=(),
                  record=(), record_every=1, metrics=None, files=())
    notes = model_warnings(sc)
    assert len(notes) == 1 and "allow_nonphysical = true" in notes[0] and "least eigenvalue -" in notes[0]
    # the study's own identified models: an indefinite one is written with the flag, a definite one without
    marked = allow_if_nonphysical(replace(model, allow_nonphysical=False), model_geometry(model))
    assert marked.allow_nonphysical
    save_model(marked, tmp_path / "again.toml")
    assert load_model(tmp_path / "again.toml").allow_nonphysical
    good = load_model(ROOT / "models" / "identified" / "prototype1" / "complete.toml")
    assert allow_if_nonphysical(good, model_geometry(good)) is good


# -- a write that fails on the way --------------------------------------------------------------------------

def test_a_failed_write_names_the_complete_files(tmp_path, monkeypatch):
    from workbench.output_dirs import OutputWriter

    w = OutputWriter(tmp_path)
    w.write("a.csv", lambda p: p.write_text("x\n"))

    def full(p):
        p.write_text("partial")
        raise OSError(28, os.strerror(28))

    with pytest.raises(OutputError) as info:
        w.write("b.json", full, "the run itself ended ok with 3 rows")
    msg = str(info.value)
    assert msg == (f"{tmp_path}: writing b.json failed (No space left on device); complete: a.csv; b.json is "
                   "incomplete (the run itself ended ok with 3 rows)")
    assert (tmp_path / "a.csv").read_text() == "x\n"  # what was flushed is kept


# -- what happened is on the page ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fault(tmp_path_factory):
    from cosim_faultfmus import build_fault_fmus

    return build_fault_fmus(tmp_path_factory.mktemp("warn_fmus"))["Fault"]


def test_a_recorded_nan_reaches_summary_csv_and_the_report(fault, tmp_path):
    """Mode 4 of the fault FMU puts a NaN into a recorded-only output: the run is ok and its warning is on
    every page; the matrix has no [metrics], so the report has no tracking-error section and says so once."""
    (tmp_path / "base.toml").write_text(f'stop = 1.0\nstep = 0.1\nrecord = ["f.y"]\n[fmus.f]\nfmu = "{fault}"\n'
                                        'parameters = { mode = 0.0, t_fault = 0.5 }\n')
    (tmp_path / "m.toml").write_text('scenario = "base.toml"\n[axes.mode]\nkey = "fmus.f.parameters.mode"\n'
                                     'values = [0.0, 4.0]\n')
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())",
                        "batch", str(tmp_path / "m.toml"), "-o", str(tmp_path / "out"), "--workers", "1",
                        "--progress", "off"], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "not computed" not in p.stderr and "KeyError" not in p.stderr, p.stderr
    assert "warning: mode-4.0: FMU 'f' (Fault.fmu): output 'y' is nan at t=0.6 s" in p.stderr, p.stderr
    rows = {r["run_id"]: r for r in csv.DictReader(open(tmp_path / "out" / "summary.csv"))}
    assert rows["mode-4.0"]["status"] == "ok" and "output 'y' is nan at t=0.6 s" in rows["mode-4.0"]["warnings"]
    assert rows["mode-0.0"]["warnings"] == ""
    page = (tmp_path / "out" / "index.html").read_text()
    assert "<h2>Warnings</h2>" in page and "output &#x27;y&#x27; is nan" in page
    assert "Tracking error over seeds" not in page and page.count("no <code>[metrics]</code>") == 1
    assert "Settled RMS not computed" not in page


PY_CLAMP = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class PyClamp(Fmi2Slave):
    """y = t clamped to at most 0.5, with a warning logged at each step that clamps it."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        self.y = min(t + h, 0.5)
        if t + h > 0.5:
            self.log(f"y clamped to 0.5 at t={t + h:.3g}", Fmi2Status.warning)
        return True
'''


def test_a_clamped_value_the_fmu_warns_about_is_on_the_page(tmp_path):
    """An FMU that logs a warning (here: it clamped its output) ends ok, and its warning is in summary.json."""
    import json

    from cosim_testfmus import build_py_fmu

    fmu = build_py_fmu("PyClamp", PY_CLAMP, tmp_path / "fmu")
    (tmp_path / "s.toml").write_text(f'stop = 1.0\nstep = 0.1\nrecord = ["c.y"]\n[fmus.c]\nfmu = "{fmu}"\n')
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())",
                        "run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "out"), "--no-plots", "--progress",
                        "off"], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "ok"
    line = next(w for w in summary["warnings"] if w.startswith("FMU 'c' logged"))
    assert "logged 5 warning(s): y clamped to 0.5 at t=0.6 | y clamped to 0.5 at t=0.7" in line, line
    assert "(and 2 more)" in line and f"warning: {line}" in p.stderr
