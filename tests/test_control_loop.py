"""The paper's loop through `workbench run`: controller FMU validation, PD+ vs PD, margins in summary.json, determinism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import fmpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from cosim_testfmus import write
from workbench.plant.exudyn_import import load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it
# (its fast module where the CPU has AVX2), so that this process runs the plant's default module
load_exudyn()

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    from workbench.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("ctrlfmus")
    for name in ("controller", "plant", "trajectory", "sensor"):
        build_fmu(name, d)
    return d


def _run(scenario: Path, out: Path, fmu_dir: Path, capsys) -> tuple[int, dict, list[str]]:
    from workbench.cli import main

    code = main(["run", str(scenario), "-o", str(out), "--fmu-dir", str(fmu_dir), "--no-build",
                 "--no-plots", "--progress", "off"])
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else {}
    return code, summary, err


def _short(tmp_path: Path, base: str, stop: float, extra: str = "") -> Path:
    return write(tmp_path / f"short_{base}", f"""
        extends = "{EXAMPLES / base}"
        stop = {stop}
        {extra}
    """)


def test_controller_fmu_passes_fmpy_validate(fmu_dir):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_dir / "controller.fmu")) == []


@pytest.fixture(scope="module")
def pd_and_pdplus(fmu_dir, tmp_path_factory):
    """One second of the paper's loop on Prototype 1 with PD+ (true parameters) and with PD."""
    from workbench.cosim.execution import run_file

    tmp = tmp_path_factory.mktemp("loop")
    out = {}
    for base in ("pdplus_prototype1.toml", "pd_prototype1.toml"):
        summary = run_file(_short(tmp, base, 1.0), tmp / base, fmu_dir=fmu_dir, build=False, plots=False)
        out[base.split("_")[0]] = summary
    return out


def test_pdplus_tracks_far_better_than_pd(pd_and_pdplus):
    pdplus, pd = pd_and_pdplus["pdplus"], pd_and_pdplus["pd"]
    assert pdplus["status"] == "ok" and pd["status"] == "ok"
    # PD: with Kp = 2.5e5 N/m, gravity alone (385 N over three legs, ~128 N each) holds
    # the sliders ~0.5 mm below the reference, and Coulomb friction (118-248 N) adds up
    # to ~1 mm more whenever a slider moves: RMS of eq. (16) at least 0.5 mm (1.3 mm measured).
    assert pd["rms_error_mm"] > 0.5
    # PD+ with the true model cancels gravity, inertia and friction; what remains is the
    # zero-order hold of the 1 kHz loop: the force is held for h = 1 ms while the
    # feedforward changes at |d tau/dt| ~ M |dddq_d| ~ 250 kg * 12 m/s^3 = 3e3 N/s, an
    # average force error ~ h/2 * 3e3 = 1.5 N, i.e. ~6 um against Kp (about 8 um measured).
    # 0.03 mm leaves a factor ~4 over that estimate, and is still 20x below PD's bound.
    assert pdplus["rms_error_mm"] < 0.03
    assert pd["rms_error_mm"] > 30 * pdplus["rms_error_mm"]
    assert pdplus["max_error_mm"] < 0.1


def test_summary_reports_gains_and_margins(pd_and_pdplus):
    ctrl = pd_and_pdplus["pdplus"]["final_outputs"]["ctrl"]
    assert [ctrl[f"Kp_used{i}"] for i in (1, 2, 3)] == [2.5e5] * 3
    assert [ctrl[f"Kd_used{i}"] for i in (1, 2, 3)] == [2.5e4] * 3
    assert ctrl["loop_stable"] is True and ctrl["steps"] == 1000
    for i in (1, 2, 3):
        # the ZOH-sampled joint loop's gain margin is 2 m / (Kd h) (test_control_gains.py)
        np.testing.assert_allclose(ctrl[f"gain_margin{i}"], 2 * ctrl[f"loop_mass{i}"] / (2.5e4 * 1e-3), rtol=1e-9)
        assert 240.0 < ctrl[f"loop_mass{i}"] < 260.0


def test_same_scenario_and_seed_give_bit_identical_results(fmu_dir, tmp_path, capsys):
    # the noisy loop (sensor FMU, seeded) run twice: byte-identical results.csv
    scenario = _short(tmp_path, "pdplus_sensor_prototype1.toml", 0.3)
    outs = []
    for k in range(2):
        code, summary, err = _run(scenario, tmp_path / f"run{k}", fmu_dir, capsys)
        assert code == 0, err
        outs.append((tmp_path / f"run{k}" / "results.csv").read_bytes())
    assert outs[0] == outs[1]
    # and the noise is really there: a different seed changes the run
    other = _short(tmp_path, "pdplus_sensor_prototype1.toml", 0.3, "seed = 2")
    code, _, err = _run(other, tmp_path / "run_seed2", fmu_dir, capsys)
    assert code == 0, err
    assert (tmp_path / "run_seed2" / "results.csv").read_bytes() != outs[0]


@pytest.mark.parametrize("param, text", [
    ('variant = "pid"', "variant"),
    ("Kp2 = -1.0", "Kp2"),
    ('model = "/nonexistent/identified.toml"', "model file not found"),
])
def test_bad_controller_setting_fails_with_one_line(fmu_dir, tmp_path, capsys, param, text):
    scenario = _short(tmp_path, "pdplus_prototype1.toml", 0.01, f"fmus.ctrl.parameters.{param}")
    code, summary, err = _run(scenario, tmp_path / "out", fmu_dir, capsys)
    assert code != 0
    assert len(err) == 1 and err[0].startswith("workbench run: error:")
    assert text in err[0] and "controller FMU" in err[0]
    assert summary["status"] == "failed"
