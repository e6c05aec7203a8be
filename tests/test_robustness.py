"""Robustness: model-file covariances, the draws, consistency and projection, and short studies end to end.

The studies run the committed Prototype 2 Model 1 (with a covariance made for the test where its own, committed
in the file, would not show what the test checks) in the study's PD+ loop for 1 s with a few draws, so that each costs a few runs of about a second.
"""

from __future__ import annotations

import base64
import json
import math
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from workbench.batch.execute import BatchOptions
from workbench.batch.run_figures import read_results_csv
from workbench.cli import main as cli_main
from workbench.errors import ModelFileError, WorkbenchError
from workbench.robot.dynamic_model import load_model, save_model
from workbench.robot.prototype import load_prototype
from workbench.study.robustness_study import (
    ConsistentProjection,
    RobustnessOptions,
    draw_parameters,
    prepare_draws,
    rigid_body_eigenvalue,
    run_robustness,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "identified" / "prototype2" / "complete.toml"
BASE = ROOT / "scenarios" / "paper" / "base.toml"
QUIET = BatchOptions(progress="off")


def _with_covariance(tmp: Path, name: str, cov: np.ndarray, values=None) -> Path:
    m = load_model(MODEL)
    return save_model(replace(m, covariance=cov, values=m.values if values is None else np.asarray(values)),
                      tmp / f"{name}.toml")


def _without_covariance(tmp: Path) -> Path:
    """The committed model as a file without its covariance (as a user's or an older model file may be)."""
    return save_model(replace(load_model(MODEL), covariance=None), tmp / "no_covariance.toml")


def _key(model, physical: str) -> int:
    """Index of the parameter that is exactly one physical parameter."""
    return next(j for j, c in enumerate(model.combinations) if c == {physical: 1.0})


# -- model files ------------------------------------------------------------------------------------------


def test_covariance_round_trips_exactly(tmp_path):
    m = load_model(MODEL)
    a = np.random.default_rng(1).normal(size=(m.size, m.size))
    cov = a @ a.T
    back = load_model(_with_covariance(tmp_path, "c", cov))
    assert_array_equal(back.covariance, cov)  # repr floats: exact
    assert load_model(_without_covariance(tmp_path)).covariance is None


@pytest.mark.parametrize("edit, expected", [
    (lambda c: c[:-1], "an array of {n} rows of {n} numbers"),
    (lambda c: c + np.triu(np.full_like(c, 1e-3), 1), "a symmetric matrix"),
    (lambda c: c - 2.0 * np.eye(len(c)), "a positive semidefinite matrix"),
])
def test_bad_covariance_is_one_line_naming_file_and_key(tmp_path, capsys, edit, expected):
    m = load_model(_without_covariance(tmp_path))
    expected = expected.format(n=m.size)
    path = tmp_path / "bad.toml"
    save_model(m, path)
    rows = edit(np.eye(m.size))
    text = path.read_text().replace("\n\n[provenance]", "\ncovariance = [" + ", ".join(
        "[" + ", ".join(repr(float(v)) for v in r) + "]" for r in rows) + "]\n\n[provenance]", 1)
    path.write_text(text)
    with pytest.raises(ModelFileError, match=f"{re.escape(str(path))}: covariance: {expected}"):
        load_model(path)
    assert cli_main(["robustness", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "covariance" in err


def test_model_without_covariance_is_refused_in_one_line(tmp_path, capsys):
    model = _without_covariance(tmp_path)
    assert cli_main(["robustness", str(model), "-o", str(tmp_path / "out"), "--progress", "off"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{model}: covariance:" in err[0] and "has none" in err[0]
    assert not (tmp_path / "out").exists()


# -- draws -----------------------------------------------------------------------------------------------


def test_draws_have_the_model_covariance_within_sampling_error():
    # a synthetic estimate of 5 parameters with correlations and scales from 1e-2 to 1e2 (and a singular
    # direction): for N Gaussian draws the sample covariance S_ij has standard deviation
    # sqrt((C_ij^2 + C_ii C_jj) / (N - 1)) and the sample mean sqrt(C_ii / N); 4 of them bound every
    # entry (a false alarm for one of the 15 + 5 entries about 1e-3 at most)
    rng = np.random.default_rng(7)
    a = rng.normal(size=(5, 4)) * np.array([1e-2, 1.0, 10.0, 1e2, 1.0])[:, None]
    cov = a @ a.T  # rank 4
    mean = np.array([1.0, -2.0, 30.0, 400.0, 0.0])
    n = 20000
    x = draw_parameters(mean, cov, n, seed=3)
    s = np.cov(x, rowvar=False)
    tol = 4 * np.sqrt((cov ** 2 + np.outer(np.diag(cov), np.diag(cov))) / (n - 1))
    assert np.all(np.abs(s - cov) <= tol)
    assert np.all(np.abs(x.mean(axis=0) - mean) <= 4 * np.sqrt(np.diag(cov) / n))
    # seeded; the first draws do not depend on how many are drawn
    assert_array_equal(draw_parameters(mean, cov, 10, seed=3), x[:10])
    assert not np.array_equal(draw_parameters(mean, cov, 10, seed=4), x[:10])


def test_zero_covariance_draws_the_estimate_exactly():
    mean = np.array([1.0 / 3.0, -7.25, 1e-9])
    assert_array_equal(draw_parameters(mean, np.zeros((3, 3)), 4, seed=0), np.tile(mean, (4, 1)))


def test_projection_makes_an_inconsistent_draw_consistent(tmp_path):
    m = load_model(_with_covariance(tmp_path, "p", np.diag(np.maximum(load_model(MODEL).values, 1.0) ** 2 * 1e-2)))
    g = load_prototype(2).geometry
    v = m.values.copy()
    v[_key(m, "J1")] = 224.0
    v[0] = -300.0  # the platform's leading inertial combination far negative: M indefinite
    bad = replace(m, values=v)
    assert rigid_body_eigenvalue(bad, g, 200) < 0
    pv, shift = ConsistentProjection(m, g)(v)
    # the semidefinite programme's point is verified to 1e-6 relative; its M is then positive semidefinite
    # at every pose to about that, and positive definite at the sampled ones (masses >= 0.1 kg)
    assert rigid_body_eigenvalue(replace(m, values=pv), g, 200) > 0
    assert shift > 1 and not np.allclose(pv, v)


@pytest.mark.parametrize("action", ["run", "project"])
def test_inconsistent_draws_are_run_as_drawn_or_projected(tmp_path, action):
    m = load_model(MODEL)  # Model 1 of Prototype 2 as committed: its rigid-body M is indefinite
    g = load_prototype(2).geometry
    assert rigid_body_eigenvalue(m, g, 200) < 0
    cov = np.diag((1e-3 * np.maximum(np.abs(m.values), 1.0)) ** 2)  # small: every draw stays inconsistent
    draws = prepare_draws(replace(m, covariance=cov), g, RobustnessOptions(draws=2, inconsistent=action, poses=200))
    assert all(not d.consistent and d.status == "pending" for d in draws)
    for d in draws:
        if action == "run":
            assert d.action == "run as drawn (inconsistent)" and d.run_values is d.values
        else:
            assert d.action.startswith("projected (largest shift")
            assert rigid_body_eigenvalue(replace(m, values=d.run_values), g, 200) > 0



def test_a_model_whose_form_has_no_consistent_point_says_so():
    # Prototype 2's committed Model 2: with its left-out parameters held at zero no physically consistent set
    # gives its forces, at its estimate as at any draw: the failure names the model, not the draw
    m = load_model(MODEL.with_name("reduced.toml"))
    g = load_prototype(2).geometry
    (d,) = prepare_draws(m, g, RobustnessOptions(draws=1, inconsistent="project", poses=200))
    assert d.status == "failed" and d.error.endswith("; the model as identified has none either"), d.error
    with pytest.raises(WorkbenchError, match="infeasible"):
        ConsistentProjection(m, g)(m.values)

# -- studies ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zero_study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust0")
    m = load_model(MODEL)
    path = _with_covariance(tmp, "zero", np.zeros((m.size, m.size)))
    opts = RobustnessOptions(draws=3, stop=1.0, run=QUIET)
    return run_robustness(path, tmp / "out", opts), opts, path


def test_zero_covariance_gives_the_plain_run_bit_for_bit(zero_study):
    res, _, _ = zero_study
    assert [d.status for d in res.draws] == ["ok"] * 3
    runs = res.out_dir / "runs"
    t0, plain = read_results_csv(runs / "draw-nominal" / "results.csv")  # the model file itself
    for d in res.draws:
        t, cols = read_results_csv(runs / f"draw-d{d.index:03d}" / "results.csv")
        assert_array_equal(t, t0)
        for k, v in plain.items():
            assert_array_equal(cols[k], v, err_msg=k)
        assert d.rms_mm == res.nominal_rms_mm
    q = res.quantiles()
    assert q["median"] == q["p5"] == q["p95"] == q["worst"] == res.nominal_rms_mm
    assert res.sensitivity and all(r.delta_plus_mm == 0.0 and r.delta_minus_mm == 0.0 for r in res.sensitivity)
    assert math.isfinite(res.true_rms_mm) and res.threshold_mm == 2 * res.true_rms_mm


def test_same_seed_reruns_nothing_and_gives_the_same_report(zero_study):
    res, opts, path = zero_study
    again = run_robustness(path, res.out_dir, opts)
    assert again.batch.n_skipped == len(again.batch.outcomes)
    a, b = res.summary(), again.summary()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    assert json.loads((res.out_dir / "robustness.json").read_text())["rms_median_mm"] == res.quantiles()["median"]


@pytest.fixture(scope="module")
def mixed_study(tmp_path_factory):
    """Uncertain J1 (a draw below zero is refused by the controller: a failed draw) and Fc1 (unused: friction
    compensation off), every other parameter known exactly."""
    tmp = tmp_path_factory.mktemp("robust1")
    m = load_model(MODEL)
    j1, fc1 = _key(m, "J1"), _key(m, "Fc1")
    cov = np.zeros((m.size, m.size))
    cov[j1, j1] = 150.0 ** 2  # J1 = 224 kg: a step of one std stays positive, a draw below -1.5 std fails
    cov[fc1, fc1] = 50.0 ** 2
    path = _with_covariance(tmp, "mixed", cov)
    n = 5
    seed = next(s for s in range(100) if 0 < np.sum(draw_parameters(m.values, cov, n, s)[:, j1] < 0) < n)
    scen = tmp / "nofriction.toml"
    scen.write_text(f'extends = "{BASE}"\nname = "nofriction"\n[fmus.ctrl.parameters]\nfriction_compensation = false\n')
    opts = RobustnessOptions(draws=n, seed=seed, stop=1.0, scenario=scen, threshold_mm=0.1, run=QUIET)
    return run_robustness(path, tmp / "out", opts), j1, fc1


def test_a_failed_draw_is_shown_with_its_reason_and_the_rest_report(mixed_study):
    res, j1, _ = mixed_study
    negative = [d for d in res.draws if d.values[j1] < 0]
    assert negative and len(negative) < len(res.draws)
    for d in res.draws:
        if d.values[j1] < 0:
            assert d.status == "failed" and "J1" in d.error, d.error
        else:
            assert d.ok
    assert res.n_failed == len(negative) and res.n_ok == len(res.draws) - len(negative)
    p, lo, hi = res.exceedance()
    assert p == np.mean(res.rms > 0.1) and lo <= p <= hi
    page = (res.out_dir / "index.html").read_text()
    fails = page[page.index("Failed draws"):]
    for d in negative:
        assert f"<td class='l'>{d.index}</td>" in fails


def test_the_sensitivity_of_an_unused_parameter_is_zero(mixed_study):
    res, j1, fc1 = mixed_study
    fc, jr = res.sensitivity[fc1], res.sensitivity[j1]
    assert fc.delta_plus_mm == 0.0 and fc.delta_minus_mm == 0.0  # the same run, bit for bit
    assert abs(jr.delta_plus_mm) > 0 and abs(jr.delta_minus_mm) > 0
    assert res.most_sensitive(1)[0].key == jr.key
    # the parameters without uncertainty have no step: zero by definition
    assert all(r.std == 0 and r.delta_plus_mm == 0 for k, r in enumerate(res.sensitivity) if k not in (j1, fc1))


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium to render the report (Debian: apt-get install -y chromium)")
    return exe


def test_report_renders_in_a_browser_with_every_figure(mixed_study, tmp_path):
    res, _, _ = mixed_study
    page = (res.out_dir / "index.html").read_text()
    pngs = re.findall(r"src='data:image/png;base64,([^']+)'", page)
    assert len(pngs) == 3  # distribution, envelope, sensitivity
    import matplotlib.image as mpimg
    import io

    for p in pngs:  # each embedded figure decodes and is not blank
        im = mpimg.imread(io.BytesIO(base64.b64decode(p)), format="png")
        assert im.shape[0] > 100 and im.std() > 0.01
    shot = tmp_path / "page.png"
    subprocess.run([_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--window-size=1300,3000", f"--screenshot={shot}", res.report.as_uri()],
                   check=True, capture_output=True, timeout=120)
    im = mpimg.imread(shot)
    assert im.shape[:2] == (3000, 1300) and im.std() > 0.05
