"""Acceptance checks of issue 5 on Prototype 1, with data simulated through the co-simulation engine.

One session-scoped set of runs (trajectory -> controller -> plant FMUs via
:mod:`workbench.cosim`) feeds every check: the records hold the plant's exact
states and forces, the noise is added afterwards (seeded), so the noise-free
and the noisy identifications share the same simulations.

Lean on purpose (the suite's budget): two of the six identification
trajectories (one period, 10 s each) and half a period (5 s) of the held-out
one, tracked by the stiff PD loop instead of PD+ (the controller FMU's PD+
evaluates the model and the forward kinematics every step and costs about
twice as much). Why the criteria still test the same thing:

* the regression uses only the recorded ``q`` and plant forces; the
  controller only decides which motion is realised (PD tracks the designed
  excitation within ~1.3 mm RMS), not what the data mean;
* 2 x 10 s give 2000 decimated samples, 6000 equations for 28 base
  parameters; every trajectory was designed alone for a low condition number
  of the base regressor (log10 about 4), so two of them already make the
  regressor full rank, and the checks are on the estimate's own standard
  deviations: with less data fewer parameters fall below 1 % relative std
  (the first check counts them so it cannot pass empty) and the noisy
  standard deviations are larger, but "within 3 std" tests the consistency
  of the estimate and its covariance just the same;
* the held-out check predicts forces on a trajectory not used for the fit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import exudyn  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import fmpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import cvxpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from workbench.experiments import runs
from workbench.experiments.data import load_trajectories
from workbench.experiments.pipeline import IdentificationOptions, identify_records

TRAJECTORIES = ("ident_1", "ident_2")


@pytest.fixture(scope="session")
def ident_options(tmp_path_factory):
    from workbench.fmu.builder import build_fmu

    fmus = tmp_path_factory.mktemp("identfmus")
    for name in ("controller", "plant", "trajectory"):
        build_fmu(name, fmus)
    return IdentificationOptions(trajectories=TRAJECTORIES,
                                 experiment=runs.ExperimentOptions(controller="pd", fmu_dir=str(fmus)))


@pytest.fixture(scope="session")
def ident_records(proto1, ident_options):
    trajs = load_trajectories(ident_options, proto1.geometry)
    out = {}
    for name, traj in trajs.items():
        periods = 0.5 if name == ident_options.validation else 1.0
        out[name] = runs.simulate(proto1, traj, replace(ident_options.experiment, periods=periods), name=name)
    return out


@pytest.fixture(scope="session")
def noise_free(proto1, ident_records, ident_options):
    # issue 5's criteria are on the 28 base parameters: without the simplification step
    from workbench.identification.simplification import SimplificationOptions

    return identify_records(proto1, ident_records, replace(ident_options, noise_free=True,
                                                   simplify=SimplificationOptions(symmetric_legs=False, straight_rods=False)))


@pytest.fixture(scope="session")
def noisy(proto1, ident_records, ident_options):
    return identify_records(proto1, ident_records, ident_options)


@pytest.fixture(scope="session")
def white_noise_only(proto1, ident_records, ident_options):
    """The drives' chain without the current sensors' offset: quantisation and white noise only."""
    p = replace(proto1, measurement=replace(proto1.measurement, current_offset=0.0))
    return identify_records(p, ident_records, ident_options)


def test_runs_went_through_the_engine(ident_records):
    for rec in ident_records.values():
        assert rec.meta["engine"] == "cosim" and rec.meta["controller"] == "pd"
        # stiff PD, Kp = 2.5e5 N/m: gravity and friction (a few hundred N per leg) leave ~1 mm;
        # far below the 0.1 m scale of the excitation, so the designed motion is realised
        assert 0.2 < rec.meta["tracking_rms_mm"] < 3.0


def test_noise_free_base_parameters_within_1_percent(noise_free):
    m1 = noise_free.reduction.complete.result
    rel_std = np.abs(m1.std / m1.values)
    well = rel_std < 0.01
    # the masses, slider/actuator inertias and friction terms are all well determined (13 measured)
    assert well.sum() >= 10
    for key, v, true in zip(np.array(noise_free.base.keys)[well], m1.values[well], noise_free.true_base[well]):
        # issue's criterion: within 1 % of the true value (measured: at most 0.4 %)
        np.testing.assert_allclose(v, true, rtol=0.01, err_msg=key)


def test_noise_free_model1_predicts_held_out_forces_within_1_percent(noise_free):
    # relative RMS over all joints and samples of the held-out run (measured ~0.04 %); both against the
    # samples the regression would use and against the plant's own states and forces
    assert noise_free.validation_error[0] < 0.01
    assert noise_free.validation_error_exact[0] < 0.01


def test_noisy_true_base_values_within_3_std(white_noise_only):
    m1 = white_noise_only.reduction.complete.result
    z = np.abs(m1.values - white_noise_only.true_base) / m1.std
    # encoder quantisation and white force noise only (the offset is a bias, not noise, and is left out
    # here); the filter makes the residuals coloured, which WLS's covariance does not model, but
    # decimation by 10 thins that correlation. Deterministic (seeded); with 21 independent normal
    # estimates a |z| > 3 would occur by chance in ~5 % of seeds, so a failure here after a change is
    # worth a look, not necessarily a bug.
    bad = [f"{k}: z = {zz:.2f}" for k, zz in zip(white_noise_only.base.keys, z) if zz >= 3.0]
    assert not bad, bad


def test_reduced_model_is_the_image_of_a_physical_parameter_set(noisy):
    """Model 2 is feasible in the paper's sense, and its mass matrix without J is positive definite."""
    from workbench.identification.checks import least_rigid_body_eigenvalue
    from workbench.identification.reduction import pseudo_inertia

    red = noisy.reduction
    sdp = next(c for c in noisy.reduced_checks if c.name == "sdp")
    assert sdp.feasible and sdp.decides
    assert "sign" in {c.name for c in noisy.reduced_checks}  # the paper's check is reported beside it
    phi = sdp.point.phi
    for b in range(7):  # every body consistent (solver tolerance 1e-6 relative)
        assert np.linalg.eigvalsh(pseudo_inertia(phi[10 * b:10 * b + 10]))[0] > -1e-6 * np.abs(phi).max()
    # the model's values are that set's image, its removed base parameters that set's zeros
    image = noisy.base.mapping @ phi
    kept = list(red.reduced.kept)
    np.testing.assert_allclose(noisy.reduced.values, image[kept], rtol=0, atol=1e-9)
    removed = [k for k in range(noisy.base.rank) if k not in kept]
    assert np.all(np.abs(image[removed]) < 1e-6 * np.abs(phi).max())
    # positive definite rigid-body mass matrix at 1000 random poses (the slider masses alone give
    # at least 3 x 0.1 kg); recomputed here with other poses than the pipeline's
    assert least_rigid_body_eigenvalue(noisy.reduced, noisy.prototype.geometry, 1000, seed=11) > 0.0
    assert noisy.least_eigenvalue["reduced"] > 0.0
    # held-out force error against the plant's exact forces: Model 2 within 1 point of Model 1's
    assert noisy.validation_error_exact[red.reduced_index] < noisy.validation_error_exact[0] + 0.01


def test_report_markdown_and_self_contained_html(noisy, tmp_path):
    import base64
    import re

    from workbench.experiments.identification_report import html_path, write_identification_report

    md = write_identification_report(noisy, tmp_path)
    html = html_path(md).read_text()
    assert md.read_text().startswith("# Identification of prototype1")
    # self-contained: the only image is Fig. 8, embedded; no external references
    srcs = re.findall(r'src="([^"]*)"', html)
    assert len(srcs) == 1 and srcs[0].startswith("data:image/png;base64,")
    assert base64.b64decode(srcs[0].split(",", 1)[1]) == (tmp_path / "fig8.png").read_bytes()
    assert "href=" not in html
    # the Table VIII analogue lists every kept parameter, and the paper comparison is there
    for i in noisy.reduction.reduced.kept:
        assert f"<td class=\"l\">{noisy.base.keys[i]}</td>" in html
    assert "Comparison with the paper" in html and "co-simulation engine" in html
    # parameters.csv holds plain numbers
    import csv

    with open(tmp_path / "parameters.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == noisy.base.rank
    for r in rows:
        float(r["model1_value"]), float(r["model1_std"]), float(r["true_value"])


def test_identification_as_a_table_and_a_figure(noisy, tmp_path):
    """``to_pandas()`` holds what ``parameters.csv`` holds; ``plot()`` draws Fig. 8's two curves over the reduction."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    from workbench.experiments.identification_report import write_identification_report

    write_identification_report(noisy, tmp_path)
    frame = noisy.to_pandas()
    with open(tmp_path / "parameters.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(frame.index) == [r["key"] for r in rows]
    # the CSV writes repr() of each float: read back, the values are the same floats
    assert list(frame["model1_value"]) == [float(r["model1_value"]) for r in rows]
    assert int(frame["in_model2"].sum()) == len(noisy.reduction.reduced.kept)
    ax = noisy.plot()
    lines = ax.get_lines()
    sizes = [len(s.kept) for s in noisy.reduction.steps]
    assert list(lines[0].get_xdata()) == sizes
    np.testing.assert_array_equal(lines[0].get_ydata(), 100 * noisy.validation_error)
