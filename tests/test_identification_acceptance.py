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

import pythonfmu  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import fmpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)
import cvxpy  # noqa: F401  (a required dependency: a broken install fails, it does not skip)

from workbench.experiments import runs
from workbench.experiments.data import load_trajectories
from workbench.experiments.pipeline import IdentificationOptions, identify_records
from workbench.plant.exudyn_import import load_exudyn

# a required dependency: a broken install fails, it does not skip; imported as the plant imports it
# (its fast module where the CPU has AVX2), so that this process runs the plant's default module
load_exudyn()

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
    # decimation by 10 thins that correlation. Deterministic (seeded); with 28 independent normal
    # estimates a |z| > 3 would occur by chance in ~5 % of seeds, so a failure here after a change is
    # worth a look, not necessarily a bug.
    bad = [f"{k}: z = {zz:.2f}" for k, zz in zip(white_noise_only.base.keys, z) if zz >= 3.0]
    assert not bad, bad


def test_models_2_and_3_as_the_readings_define_them(noisy):
    """Model 2 is the loop's first feasible set at its own estimate; Model 3 is Model 1 made consistent.

    Model 2 (when the loop found one): the sign rule and the semidefinite check hold, and the
    consistent standard set's image is the kept estimate itself (no shift; verification tolerance
    1e-6 relative); its values are the reduced set's least-squares estimate and its covariance
    that estimate's. Model 3: consistent (its own check holds on all 28), Model 1's covariance.
    At 1000 random poses (other poses than the pipeline's): Model 3's rigid-body mass matrix
    M - diag(J) is positive definite; Model 2's whole M (what the controller inverts) is. Model 2's
    rigid-body part need not be: the check leaves its removed parameters free, and zeroing them
    takes what they carried out of the rigid body (here the platform mass term b01 among them;
    the reports give its least eigenvalue).
    """
    from workbench.identification.checks import least_rigid_body_eigenvalue
    from workbench.identification.reduction import pseudo_inertia, sdp_check

    red = noisy.reduction
    assert noisy.complete.size == noisy.base.rank == 28
    if red.reduced is None:  # the floor: reported, no Model 2
        assert noisy.reduced is None and "floor" in red.describe()
    else:
        assert [c.name for c in noisy.reduced_checks] == ["sign", "sdp"] and all(c.feasible for c in noisy.reduced_checks)
        phi = next(c for c in noisy.reduced_checks if c.name == "sdp").point.phi
        for b in range(7):  # every body consistent (solver tolerance 1e-6 relative)
            assert np.linalg.eigvalsh(pseudo_inertia(phi[10 * b:10 * b + 10]))[0] > -1e-6 * np.abs(phi).max()
        kept = list(red.reduced.kept)
        np.testing.assert_allclose((noisy.base.mapping @ phi)[kept], noisy.reduced.values, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(noisy.reduced.values, red.reduced.result.values)
        np.testing.assert_array_equal(noisy.reduced.covariance, red.reduced.result.covariance)
        # every set before it failed the loop's check
        assert all(not s.feasible for s in red.steps[:red.reduced_index])
        from workbench.identification.base import BaseOptions, random_samples

        q, _, _ = random_samples(noisy.prototype.geometry, BaseOptions(n_samples=1000, seed=11))
        assert np.min(np.linalg.eigvalsh(noisy.reduced.mass_matrix(noisy.prototype.geometry, q))) > 0.0
    m3 = noisy.consistent
    assert m3.kind == "consistent" and m3.keys == noisy.complete.keys
    assert sdp_check(noisy.base.mapping, range(noisy.base.rank), m3.values).feasible
    np.testing.assert_array_equal(m3.covariance, noisy.complete.covariance)
    assert least_rigid_body_eigenvalue(m3, noisy.prototype.geometry, 1000, seed=11) > 0.0
    assert noisy.least_eigenvalue["consistent"] > 0.0


@pytest.fixture(scope="session")
def offset_models(proto1, ident_records, ident_options):
    """Model 1 from the offset alone (no white noise, no quantisation: level 0) and from no offset at all."""
    from workbench.experiments.measurement import NoiseOptions, drive_offsets

    zero = replace(ident_options, noise=NoiseOptions(level=0.0, seed=3, offset_level=0.0))
    offset = replace(ident_options, noise=NoiseOptions(level=0.0, seed=3, offset_level=1.0))
    a, b = identify_records(proto1, ident_records, zero), identify_records(proto1, ident_records, offset)
    return a.complete, b.complete, drive_offsets(proto1.measurement, offset.noise)


def _loop(tmp, name, model, drives, fmu_dir):
    from cosim_testfmus import write
    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario
    from workbench.robot.dynamic_model import save_model

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    mfile = save_model(model, tmp / f"{name}.toml")
    sc = write(tmp / f"{name}_loop.toml", f"""
        extends = "{root / 'scenarios' / 'examples' / 'pdplus_prototype1.toml'}"
        stop = 3.0
        fmus.traj.parameters.trajectory_file = "{root / 'scenarios' / 'trajectories' / 'test_1.toml'}"
        fmus.ctrl.parameters.model = "{mfile}"
        fmus.plant.parameters.drives = "{drives}"
    """)
    run = simulate_scenario(load_scenario(sc), MasterOptions(fmu_dir=fmu_dir, isolate=False))
    assert run.status == "ok", run.error
    return run


def test_the_measurement_chain_is_one_chain(offset_models, ident_options, tmp_path):
    """The current sensors' offset alone: Model 1 identified and run through the same drives tracks as without it.

    The offset is absorbed exactly (vertical rails: a constant force per drive lies in the span of
    m_i's gravity and (m_i + J_i)'s inertia columns): the model commands the offset more, the
    drives, which regulate against the same sensors, take it off again. So the loop is the
    offset-free loop to the rounding of the two regressions (1e-9 relative in the commands): the
    slider positions agree within 1e-9 m (the integrator's tolerance scale; the tracking errors are
    tens of um). Without the offset in the loop (the earlier, split chain) the absorbed gravity
    term becomes a spurious force of the offset's size, and the positions differ by the offset over
    the stiffness Kp, tens of um.
    """
    from workbench.plant.drives import save_drive_offsets

    clean, absorbed, offsets = offset_models
    assert np.max(np.abs(offsets)) > 5.0  # N: a real offset (1 % of 1357 N rated, per drive and seed)
    # absorbed: m_i up by o_i / g and J_i down by o_i / g (or the base parameters that hold them)
    assert not np.allclose(clean.values, absorbed.values, rtol=1e-6, atol=1e-6)
    fmu_dir = ident_options.experiment.fmu_dir
    drives = save_drive_offsets(tmp_path / "drives.toml", offsets)
    ideal = _loop(tmp_path, "clean", clean, "", fmu_dir)
    chain = _loop(tmp_path, "absorbed", absorbed, str(drives), fmu_dir)
    split = _loop(tmp_path, "split", absorbed, "", fmu_dir)
    for i in (1, 2, 3):
        np.testing.assert_allclose(chain[f"plant.q{i}"], ideal[f"plant.q{i}"], rtol=0, atol=1e-9)
    from workbench.cosim.result_files import summarize

    assert summarize(chain)["rms_error_mm"] == pytest.approx(summarize(ideal)["rms_error_mm"], rel=1e-6)
    # the commands differ by exactly the offsets (the drives take them off)
    for i in (1, 2, 3):
        np.testing.assert_allclose(chain[f"ctrl.tau{i}"] - ideal[f"ctrl.tau{i}"], offsets[i - 1], rtol=0, atol=1e-5)
    gap = max(np.max(np.abs(split[f"plant.q{i}"] - ideal[f"plant.q{i}"])) for i in (1, 2, 3))
    assert gap > 0.3 * np.max(np.abs(offsets)) / 2.5e5  # the split chain is off by about offset / Kp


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
    # the Table VIII analogue lists every kept parameter (or says there is no Model 2), and the paper comparison is there
    if noisy.reduction.reduced is None:
        assert "no Model 2" in html
    for i in (noisy.reduction.reduced.kept if noisy.reduction.reduced is not None else ()):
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
    red = noisy.reduction.reduced
    assert int(frame["in_model2"].sum()) == (len(red.kept) if red is not None else 0)
    ax = noisy.plot()
    lines = ax.get_lines()
    sizes = [len(s.kept) for s in noisy.reduction.steps]
    assert list(lines[0].get_xdata()) == sizes
    np.testing.assert_array_equal(lines[0].get_ydata(), 100 * noisy.validation_error)


def test_identified_as_the_records_arrive_is_identified_alike(proto1, ident_options, monkeypatch):
    """What ``workbench identify`` runs (:func:`simulate_and_identify`: the runs in two processes, this
    one preparing beside them, computing each record's equations as it arrives and fitting the excitation
    records while the held-out run simulates) gives the models :func:`identify_records` gives on the same
    records, bit for bit, and says the same steps in the same order: the regressor is computed sample by
    sample, so the records' equations computed apart and stacked are the stacked records' equations."""
    import workbench.experiments.job as job
    from workbench.experiments.pipeline import record_equations

    fits = []
    real_fit = job.fit_equations
    monkeypatch.setattr(job, "fit_equations", lambda *a, **k: fits.append(1) or real_fit(*a, **k))
    said, said_again, arrived = [], [], []
    run = job.simulate_and_identify(proto1, ident_options, workers=2, on_step=said.append,
                                    on_simulation=lambda name, f: arrived.append(name) if f >= 1.0 else None)
    # three runs on two processes: the held-out run starts last and (nearly always) ends last; the fit comes
    # before it exactly when it does
    assert fits == ([1] if arrived[-1] == ident_options.validation else [])
    again = identify_records(proto1, run.records, ident_options, progress=said_again.append)
    assert said == said_again and any(m.startswith("reduction") for m in said)
    _assert_same_models(run.identification, again)
    # the early fit itself, whatever the order of the runs above
    eqs = {n: record_equations(proto1, n, run.records[n], ident_options) for n in run.records}
    early = job.fit_equations(proto1, {n: eqs[n] for n in ident_options.trajectories}, ident_options)
    _assert_same_models(identify_records(proto1, run.records, ident_options, equations=eqs, fit=early), again)
    # and each record's equations are rows of the stacked regressor
    eq = [eqs[n] for n in ident_options.trajectories]
    from workbench.experiments.measurement import concatenate
    from workbench.experiments.pipeline import SMOOTHING_VELOCITY
    from workbench.identification.base import base_parameters
    from workbench.robot import dynamics as dyn

    s = concatenate([e.samples for e in eq])
    base = base_parameters(proto1.geometry, ident_options.base, ident_options.simplify)
    w = base.regressor(dyn.regressor(proto1.geometry, s.q, s.dq, s.ddq, smoothing_velocity=SMOOTHING_VELOCITY))
    np.testing.assert_array_equal(np.concatenate([e.regressor for e in eq]), w)


def _assert_same_models(a, b):
    """Two identifications give the same models, checks and errors, bit for bit."""
    for kind in ("complete", "reduced", "consistent"):
        ma, mb = getattr(a, kind), getattr(b, kind)
        assert (ma is None) == (mb is None)
        if ma is not None:
            assert ma.keys == mb.keys and ma.provenance == mb.provenance
            for field in ("values", "std", "covariance"):
                np.testing.assert_array_equal(getattr(ma, field), getattr(mb, field), err_msg=f"{kind}.{field}")
    np.testing.assert_array_equal(a.validation_error, b.validation_error)
    np.testing.assert_array_equal(a.validation_error_exact, b.validation_error_exact)
    assert a.consistent_error == b.consistent_error and a.least_eigenvalue == b.least_eigenvalue
