"""Identification experiments on the plant (short runs), data files, bad input, committed models, CLI."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from workbench.cli import main as cli_main
from workbench.errors import IdentificationError
from workbench.experiments import measurement as exp
from workbench.experiments import runs
from workbench.identification.simplification import SimplificationOptions
from workbench.experiments.data import trajectory_dir
from workbench.experiments.pipeline import IdentificationOptions, identify_records
from workbench.robot import dynamics as dyn
from workbench.robot import load_prototype
from workbench.robot.dynamic_model import load_model
from workbench.robot.prototype import models_dir
from workbench.robot.trajectory import load_trajectory


@pytest.fixture(scope="module")
def traj():
    return load_trajectory(trajectory_dir() / "ident_4.toml")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    import pythonfmu  # noqa: F401  (required: fails, never skips)
    from workbench.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("identexpfmus")
    for name in ("controller", "plant", "trajectory"):
        build_fmu(name, d)
    return str(d)


@pytest.fixture(scope="module")
def record(proto1, traj, fmu_dir):
    # 2 s of the fastest identification trajectory through the co-simulation engine (the default:
    # PD+ with the true model): enough to exercise the loop and the filters
    return runs.simulate(proto1, traj, runs.ExperimentOptions(periods=0.2, fmu_dir=fmu_dir), name="ident_4")


def test_record_tracks_and_obeys_model(proto1, record):
    assert record.t.shape[0] == 2000
    assert record.meta["engine"] == "cosim" and record.meta["controller"] == "pdplus"
    # PD+ with the true model: tracking within 0.1 mm (the 1 kHz zero-order hold leaves ~0.01 mm)
    assert np.abs(record.q - record.qd).max() < 1e-4
    x = exp.exact_samples(record)
    pred = dyn.inverse_dynamics(proto1, x.q, x.dq, x.ddq)
    # the plant's states satisfy the model with the force of the step that led to them: 1e-3 of the
    # force scale (the rest is the plant's step-to-step chatter near velocity reversals, about 1 N)
    assert np.sqrt(np.mean((pred - x.tau) ** 2)) < 1e-3 * np.sqrt(np.mean(x.tau**2))


def test_direct_plant_path_agrees_with_the_engine(proto1, traj, record):
    # the first implementation (Plant from Python, PD + inverse-dynamics feed-forward) as a cross-check:
    # both loops track within ~0.01 mm, so the realised motions agree to well under 0.05 mm
    direct = runs.simulate(proto1, traj, runs.ExperimentOptions(periods=0.2, engine="direct"), name="ident_4")
    assert direct.meta["engine"] == "direct"
    assert_allclose(direct.t, record.t, rtol=0, atol=1e-12)
    assert np.abs(direct.q - record.q).max() < 5e-5
    # the forces differ where the laws differ (friction compensated on the measured vs the desired
    # velocity's sign near reversals), but not on average: RMS difference below 2 % of the RMS force
    rms = np.sqrt(np.mean(record.tau**2))
    assert np.sqrt(np.mean((direct.tau - record.tau) ** 2)) < 0.02 * rms


@pytest.mark.parametrize("field, value, text", [("engine", "matlab", "engine"), ("controller", "pid", "controller")])
def test_bad_experiment_options(proto1, traj, field, value, text):
    with pytest.raises(IdentificationError, match=text):
        runs.simulate(proto1, traj, replace(runs.ExperimentOptions(periods=0.01), **{field: value}))


def test_measurement_noise_seeded_and_filters(proto1, record):
    chain = proto1.measurement
    a = exp.measure(record, chain, exp.NoiseOptions(seed=3))
    b = exp.measure(record, chain, exp.NoiseOptions(seed=3))
    c = exp.measure(record, chain, exp.NoiseOptions(seed=4))
    assert_allclose(a.tau, b.tau, rtol=0, atol=0)
    assert not np.allclose(a.tau, c.tau)
    x = exp.exact_samples(record)
    # 1.25 um encoder steps, 15 Hz filter: velocity error ~1e-5 m/s, acceleration ~1e-3 m/s^2 (RMS);
    # bounds as before the chain (when 10 um Gaussian noise gave 5e-5 and 5e-3), 5x above those
    assert np.sqrt(np.mean((a.dq - x.dq) ** 2)) < 2.5e-4
    assert np.sqrt(np.mean((a.ddq - x.ddq) ** 2)) < 2.5e-2
    assert a.size == x.size == len(range(200, 1800, 10))


def test_measurement_chain_against_its_definition(proto1, record):
    """Quantised positions, white noise and a per-drive offset on the force, as the chain defines them."""
    chain = proto1.measurement
    assert chain.position_step == pytest.approx(0.005 / 4000, rel=1e-15)
    assert chain.rated_force == pytest.approx(2 * np.pi * 0.9 * 1.2 / 0.005, rel=1e-15)
    q, tau = exp.drive_readings(record, chain, exp.NoiseOptions(seed=1))
    counts = q / chain.position_step
    assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)  # whole counts (float rounding of 2e5 counts)
    assert np.max(np.abs(q - record.q)) <= 0.5 * chain.position_step * (1 + 1e-6)
    q0, tau0 = exp.drive_readings(record, chain, exp.NoiseOptions(level=0.0, offset_level=0.0))
    assert_allclose(q0, record.q, rtol=0, atol=0)  # levels 0: exact
    assert_allclose(tau0, record.tau, rtol=0, atol=0)
    # the offset has its own level: white noise and quantisation off, the offset alone, the seed's
    q1, tau1 = exp.drive_readings(record, chain, exp.NoiseOptions(level=0.0, seed=2))
    assert_allclose(q1, record.q, rtol=0, atol=0)
    off = exp.drive_offsets(chain, exp.NoiseOptions(seed=2))
    assert_allclose(tau1 - record.tau, np.broadcast_to(off, tau1.shape), rtol=0, atol=1e-9)
    assert np.all(np.abs(off) > 0) and np.all(np.abs(off) < 4 * chain.current_offset * chain.rated_force)
    # force error = white noise + a constant offset per drive, the same offset in every run (stream) of a seed
    level = 4.0
    e = [exp.drive_readings(record, chain, exp.NoiseOptions(level=level, seed=7), stream=s)[1] - record.tau
         for s in (0, 1)]
    offset = [x.mean(axis=0) for x in e]
    white = level * chain.current_noise * chain.rated_force
    n = e[0].shape[0]
    # the two runs' offsets agree within 5 standard errors of the white noise's mean, and they are the
    # seed's drives' offsets (offset level 1, whatever the white noise's level)
    assert np.all(np.abs(offset[0] - offset[1]) < 5 * white * np.sqrt(2.0 / n))
    assert np.all(np.abs(offset[0] - exp.drive_offsets(chain, exp.NoiseOptions(seed=7))) < 5 * white * np.sqrt(1.0 / n))
    # the white part has the stated standard deviation: a standard deviation estimated from n = 2000
    # samples has a relative standard error of 1/sqrt(2n) = 1.6 %; 5 % is three of them
    assert_allclose((e[0] - offset[0]).std(axis=0), white, rtol=0.05)
    with pytest.raises(IdentificationError, match="level"):
        exp.measure(record, chain, exp.NoiseOptions(level=-1.0))


def test_data_file_round_trip_and_mismatch(tmp_path, record, traj):
    path = exp.save_record(record, tmp_path / "ident_4.npz")
    back = exp.load_record(path, load_prototype(1), traj)
    assert_allclose(back.tau, record.tau, rtol=0, atol=0)
    with pytest.raises(IdentificationError, match="meta.prototype"):
        exp.load_record(path, load_prototype(2), traj)
    with pytest.raises(IdentificationError, match="meta.trajectory"):
        exp.load_record(path, load_prototype(1), replace(traj, q0=traj.q0 + 0.01))
    with pytest.raises(IdentificationError, match="not found"):
        exp.load_record(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(IdentificationError, match="not a workbench"):
        exp.load_record(tmp_path / "junk.npz")


def _records(record, n):
    opts = IdentificationOptions()
    out = {}
    for name in (*opts.trajectories, opts.validation):
        out[name] = replace(record, name=name, t=record.t[:n], q=record.q[:n], dq=record.dq[:n], ddq=record.ddq[:n],
                            tau=record.tau[:n], qd=record.qd[:n])
    return out


def test_identify_bad_data(proto1, record):
    # without the simplification: 28 base parameters
    opts = IdentificationOptions(noise_free=True, simplify=SimplificationOptions(symmetric_legs=False, straight_rods=False))
    # 0.45 s per run: after the 0.2 s trims, 6 x 5 samples for 28 parameters
    with pytest.raises(IdentificationError, match="samples"):
        identify_records(proto1, _records(record, 450), opts)
    # the same short runs repeated: 2 s of one trajectory cannot separate 28 parameters
    with pytest.raises(IdentificationError, match="rank-deficient regressor"):
        identify_records(proto1, _records(record, 2000), opts)
    # data of another prototype
    other = {k: replace(v, meta={**v.meta, "prototype": "prototype2"}) for k, v in _records(record, 2000).items()}
    with pytest.raises(IdentificationError, match="prototype2"):
        identify_records(proto1, other, opts)


@pytest.mark.parametrize("n", [1, 2, 3, "rig"])
def test_committed_models(n):
    """The committed models, re-checked here: Model 2 passes the loop's check at its values, Model 3 is consistent."""
    from workbench.identification.base import base_parameters
    from workbench.identification.reduction import sdp_check, sign_check

    proto = load_prototype(n)
    folder = models_dir() / "identified" / (n if isinstance(n, str) else f"prototype{n}")
    complete, consistent = load_model(folder / "complete.toml"), load_model(folder / "consistent.toml")
    assert complete.kind == "complete" and consistent.kind == "consistent"
    base = base_parameters(proto.geometry, IdentificationOptions().base, IdentificationOptions().simplify)
    assert base.keys == complete.keys == consistent.keys and base.rank == 28  # today's untied base parameters
    assert complete.covariance.shape == (28, 28)
    np.testing.assert_array_equal(consistent.covariance, complete.covariance)  # Model 1's: see its provenance
    assert sdp_check(base.mapping, range(28), consistent.values).feasible
    if (folder / "reduced.toml").is_file():
        reduced = load_model(folder / "reduced.toml")
        assert reduced.kind == "reduced" and set(reduced.keys) <= set(complete.keys)
        kept = [base.keys.index(k) for k in reduced.keys]
        assert sign_check(reduced.values, [base.combinations[i] for i in kept], list(reduced.keys)).feasible
        chk = sdp_check(base.mapping, kept, reduced.values)
        assert chk.feasible, chk.violations
    else:
        assert "no feasible set" in complete.provenance["reduction"]


def test_cli_reuse_without_data(tmp_path, capsys):
    code = cli_main(["identify", "--prototype", "1", "--reuse-data", "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "data file not found" in err and len(err.strip().splitlines()) == 1


def test_a_simulation_worker_imports_neither_scipy_nor_cvxpy():
    # a spawned simulation worker imports its initializer's module and its task's
    # (workbench.experiments.worker, workbench.experiments.runs), neither of which needs scipy or cvxpy:
    # importing them costs each worker ~0.25 s of CPU time at start-up, beside the runs (bench/identification.py)
    from workbench.experiments.data import simulation_pool

    with simulation_pool(1) as pool:
        loaded = pool.submit(eval, "sorted(m for m in __import__('sys').modules if m.split('.')[0] in ('scipy', 'cvxpy'))")
        assert loaded.result(timeout=120) == []


def test_simulate_data_work_beside_the_runs_and_records_as_they_arrive(proto1):
    """``meanwhile`` runs in a thread once the runs are submitted; ``on_record`` gets every record, in this
    thread, after ``meanwhile`` ended; the records are those of one process; a failing ``on_record``
    stops the data and raises."""
    import threading
    import time

    from workbench.experiments.data import simulate_data

    opts = IdentificationOptions(trajectories=("ident_1", "ident_2"),
                                 experiment=runs.ExperimentOptions(engine="direct", periods=0.05))
    seen: list = []
    side: dict = {}

    def meanwhile():
        time.sleep(3.0)  # longer than the three 0.5 s runs and the pool's start (~1.5 s): on_record must wait
        side.update(thread=threading.current_thread().name, ended=time.perf_counter())

    def on_record(name, record):
        seen.append((name, time.perf_counter(), threading.current_thread() is threading.main_thread(), record))

    records = simulate_data(proto1, opts, workers=2, meanwhile=meanwhile, on_record=on_record)
    assert sorted(n for n, *_ in seen) == sorted(records) == ["ident_1", "ident_2", "ident_validation"]
    assert side["thread"] != threading.main_thread().name
    assert all(main and t >= side["ended"] for _, t, main, _ in seen)
    assert all(rec is records[n] for n, _, _, rec in seen)
    alone = simulate_data(proto1, opts, workers=1)
    for n in records:
        for field in ("t", "q", "dq", "ddq", "tau"):
            np.testing.assert_array_equal(getattr(records[n], field), getattr(alone[n], field))

    def failing(name, record):
        raise IdentificationError(f"cannot take {name}")

    with pytest.raises(IdentificationError, match="cannot take"):
        simulate_data(proto1, opts, workers=2, on_record=failing)


@pytest.mark.parametrize("argv, text", [
    (["--prototype", "9"], "prototype file not found"),
    (["--prototype", "1", "--noise-level", "-1"], "--noise-level -1.0: expected a finite number >= 0"),
])
def test_cli_bad_prototype_or_level_is_one_line_before_any_progress(tmp_path, capsys, argv, text):
    code = cli_main(["identify", *argv, "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert text in err and len(err.strip().splitlines()) == 1, err
