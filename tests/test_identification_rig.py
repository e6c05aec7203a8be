"""Identification on the rig: the experiment records what the rig measures; the rig study's matrix and flag."""

from dataclasses import replace

import numpy as np
import pytest
# Imported before any FMU runs in this process: otherwise a slave imports pythonfmu from its FMU's resources, and a
# later in-process build (tests/test_cosim_workbench_fmus.py, when run after this file) takes the subprocess path.
import pythonfmu  # noqa: F401

from workbench.batch.matrix import load_matrix
from workbench.errors import IdentificationError
from workbench.experiments.measurement import (
    FilterOptions,
    NoiseOptions,
    drive_readings,
    load_record,
    measure,
    save_record,
)
from workbench.experiments.runs import ExperimentOptions, simulate
from workbench.experiments.data import load_data, load_trajectories
from workbench.experiments.pipeline import IdentificationOptions
from workbench.robot.prototype import load_prototype
from workbench.study.identified import data_folder, identification_options, is_rig
from workbench.study.rig_report import path_error_mm
from workbench.study.study_run import ABLATION_AXIS, rig_matrix, study_jobs

SEED = 3


@pytest.fixture(scope="module")
def rig_record():
    """1.5 s of identification trajectory 1 on the whole rig, drive seed 3, noise stream 2."""
    rig = load_prototype("rig")
    traj = load_trajectories(IdentificationOptions(), rig.geometry)["ident_1"]
    opts = ExperimentOptions(engine="rig", periods=1.5 / traj.period, drive_seed=SEED, drive_stream=2)
    return rig, simulate(rig, traj, opts, name="ident_1")


def test_rig_record_holds_the_encoder_readings_and_the_force_from_current(rig_record):
    rig, rec = rig_record
    m = rig.measurement
    assert rec.measured and rec.exact is not None and rec.meta["drive_seed"] == SEED
    # q: whole encoder counts (1.25 um); 1e-6 of a count is rounding of q = n * step in doubles
    counts = rec.q / m.position_step
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    # ... of the motor side: near the slider (spring deflection, about 10 um, plus a count), not equal to it
    dev = np.abs(rec.q - rec.exact["q"])
    assert dev.max() < 50e-6 and dev.max() > m.position_step
    # tau: the drives' force from current = applied force + the seed's offsets + white noise of 0.5 % rated.
    # The offsets are the drive FMU's first draws of its seed (workbench/fmu/drive_slave.py).
    offsets = m.rated_force * m.current_offset * np.random.Generator(np.random.PCG64(SEED)).standard_normal(3)
    e = rec.tau - rec.exact["tau"]
    n = e.shape[0]
    sigma = m.rated_force * m.current_noise
    # the mean error: the offsets to 5 standard errors of the noise plus 0.5 N for the lag (the current at the
    # tick against the step's mean force: T / h = 0.08 of a step-to-step change of a few newtons)
    assert np.all(np.abs(e.mean(axis=0) - offsets) < 5 * sigma / np.sqrt(n) + 0.5)
    assert np.all(np.abs(e.std(axis=0) / sigma - 1) < 0.1)  # 1500 samples: 10 % is over 5 sd of the std


def test_measure_of_a_rig_record_filters_the_readings_without_a_second_chain(rig_record):
    from scipy.signal import butter, filtfilt

    rig, rec = rig_record
    filt = FilterOptions()
    a = measure(rec, rig.measurement, NoiseOptions(seed=0), filt, stream=0)
    b = measure(rec, rig.measurement, NoiseOptions(seed=9), filt, stream=5)
    for k in ("q", "dq", "ddq", "tau"):
        assert np.array_equal(getattr(a, k), getattr(b, k))  # no noise is added: seeds do not matter
    bb, aa = butter(filt.order, filt.cutoff / (0.5 / rec.meta["step"]))
    k0 = int(round(filt.trim / rec.meta["step"]))
    assert np.array_equal(a.q, filtfilt(bb, aa, rec.q, axis=0)[k0:rec.t.shape[0] - k0:filt.decimate])
    assert np.array_equal(a.tau, filtfilt(bb, aa, rec.tau, axis=0)[k0:rec.t.shape[0] - k0:filt.decimate])
    with pytest.raises(IdentificationError, match="second measurement chain"):
        drive_readings(rec, rig.measurement)
    with pytest.raises(IdentificationError, match="level 1"):
        measure(rec, rig.measurement, NoiseOptions(level=2.0))


def test_rig_record_round_trip_and_seed_check(rig_record, tmp_path):
    rig, rec = rig_record
    save_record(rec, tmp_path / "ident_1.npz")
    back = load_record(tmp_path / "ident_1.npz", rig)
    assert back.measured and all(np.array_equal(back.exact[k], rec.exact[k]) for k in rec.exact)
    assert np.array_equal(back.tau, rec.tau)
    opts = identification_options("rig", SEED + 1)
    opts = replace(opts, trajectories=("ident_1",), validation="ident_1")
    with pytest.raises(IdentificationError, match="drive_seed"):
        load_data(rig, opts, tmp_path)


def test_study_options_of_the_rig_and_of_a_prototype():
    o = identification_options("rig", 2)
    assert is_rig("rig") and o.experiment.engine == "rig" and o.experiment.drive_seed == 2 and o.noise.seed == 2
    p = identification_options("3", 2)
    assert p.experiment.engine == "cosim" and p.noise.seed == 2
    assert replace(p, experiment=replace(p.experiment, fmu_dir=None)) == replace(
        IdentificationOptions(), noise=NoiseOptions(seed=2))  # the prototypes' options are as before
    assert data_folder("d", "rig", 4).parts[-2:] == ("rig", "seed4")
    assert data_folder("d", "3", 4).parts[-1] == "prototype3"
    with pytest.raises(IdentificationError, match="own chain"):
        identification_options("rig", 0, level="4")


def test_rig_matrix_expands_as_documented(tmp_path):
    m = load_matrix(rig_matrix(), variables={"identified": str(tmp_path), "ident_noise": "1"})
    runs = m.runs

    def count(**want):
        return sum(all(r.coord(k) == v for k, v in want.items()) for r in runs)

    # the whole rig: 4 trajectories x (3 models x 5 seeds + 3 references x seed 0)
    assert count(effects="all") == 4 * (3 * 5 + 3)
    # the ablation: 8 values (7 effects and "none") x 4 trajectories x 4 models x seeds 0-2, and "true" with none
    effects = ("none", "elasticity", "lag", "saturation", "quantisation", "delay", "ripple", "payload")
    for e in effects:
        for model in ("complete", "reduced", "complete-reid", "reduced-reid"):
            assert count(effects=e, model=model) == 4 * 3
        assert {r.coord("seed") for r in runs if r.coord(ABLATION_AXIS) == e} == {"0", "1", "2"}
    assert count(effects="none", model="true") == 4 and count(effects="none", model="true", seed="0") == 4
    assert count(effects="all", model="complete-reid") == 0
    assert count(model="consistent") == count(effects="all", model="consistent") == 4 * 5  # Model 3: the whole rig
    assert len(runs) == 72 + 8 * 4 * 4 * 3 + 4
    jobs = study_jobs(m)
    # five seeds on the whole rig, then one re-identification per ablation value and seed 0-2
    assert [(j.prototype, j.seed, j.level, j.simplify, j.effects) for j in jobs if j.effects == "all"] == [
        ("rig", s, "1", False, "all") for s in range(5)]
    assert sorted((j.effects, j.seed) for j in jobs if j.effects != "all") == sorted(
        (e, s) for e in effects for s in range(3))
    reid = next(r for r in runs if r.coord("model") == "reduced-reid" and r.coord("effects") == "lag")
    assert dict(reid.overrides)["fmus.ctrl.parameters.model"] == (
        f"file:{tmp_path}/rig-off-lag/prototyperig/seed0/reduced.toml")
    from workbench.study.identified import model_folder

    job = next(j for j in jobs if j.effects == "lag")
    assert model_folder(tmp_path, job) == tmp_path / "rig-off-lag" / "prototyperig" / "seed0"
    run = next(r for r in runs if r.coord("model") == "reduced" and r.coord("seed") == "4")
    over = dict(run.overrides)
    assert over["fmus.ctrl.parameters.model"] == f"file:{tmp_path}/noise1/prototyperig/seed4/reduced.toml"
    assert over["fmus.ctrl.parameters.prototype"] == "3"
    # the drives that identified the seed's models run them (one measurement chain: their offsets)
    assert over["fmus.drive.parameters.seed"] == 4 and over["seed"] == 4
    # each ablation value switches off in the loop what the re-identification's experiments switch off
    from workbench.experiments.runs import RIG_SWITCHES
    from workbench.study.identified import rig_off

    for e in effects:
        over = dict(next(r for r in runs if r.coord("effects") == e).overrides)
        off = sorted(k for k, v in over.items() if v is False)
        assert off == sorted(k for x in rig_off(e) for k in RIG_SWITCHES[x])
    assert len(rig_off("none")) == 8 and sum(len(RIG_SWITCHES[x]) for x in rig_off("none")) == 9


def test_study_flag_rig_selects_the_rig_matrix(monkeypatch):
    import workbench.study.study_run as run_mod
    from workbench.cli import main as cli_main

    seen = {}

    def fake(options, progress=None):
        seen["options"] = options
        raise IdentificationError("stop here")

    monkeypatch.setattr(run_mod, "run_study", fake)
    assert cli_main(["study", "--rig", "--progress", "off"]) != 0
    assert seen["options"].matrix == rig_matrix() and str(seen["options"].output) == "runs/rig"
    seen.clear()
    assert cli_main(["study", "--rig", "--sweep"]) != 0 and not seen


def test_path_error_is_the_platform_displacement():
    g = load_prototype("rig").geometry
    qd = np.array([[0.25, 0.25, 0.25], [0.30, 0.22, 0.27]])
    assert path_error_mm(g, qd, qd) == 0.0
    # the three sliders 1 mm higher lift the platform by 1 mm without turning it
    assert path_error_mm(g, qd + 1e-3, qd) == pytest.approx(1.0, abs=1e-9)


def test_rig_experiment_with_every_effect_off_is_the_prototype3_experiment(tmp_path):
    """The rig's loop with its effects off records Prototype 3's experiment: the exact states and forces.

    The bound is the foundation's (tests/test_rig.py, every effect off against the Prototype 3
    loop): 1e-9 m and 1e-9 N, i.e. rounding of the same arithmetic.
    """
    from workbench.study.identified import rig_off

    from workbench.plant.drives import save_drive_offsets

    rig, p3 = load_prototype("rig"), load_prototype("3")
    traj = load_trajectories(IdentificationOptions(), rig.geometry)["ident_2"]
    periods = 1.0 / traj.period
    a = simulate(rig, traj, ExperimentOptions(engine="rig", periods=periods, rig_off=rig_off("none")), name="ident_2")
    # the same drives on both sides (one measurement chain): the rig drive's current-sensor offsets of
    # its seed (0), as it draws them, given to Prototype 3's plant
    m = rig.measurement
    offsets = m.rated_force * m.current_offset * np.random.Generator(np.random.PCG64(0)).standard_normal(3)
    drives = save_drive_offsets(tmp_path / "drives.toml", offsets)
    b = simulate(p3, traj, ExperimentOptions(engine="cosim", periods=periods, drives=str(drives)), name="ident_2")
    n = a.t.shape[0]  # the rig's record ends a step earlier (the encoder reading of the last step is not in it)
    assert np.allclose(a.t, b.t[:n], rtol=0, atol=1e-12)
    assert np.max(np.abs(a.exact["q"] - b.q[:n])) < 1e-9
    assert np.max(np.abs(a.exact["tau"] - b.tau[:n])) < 1e-9
    assert np.max(np.abs(a.q - b.q[:n])) < 1e-9  # no counts, no spring: the reading is the slider's position
    with pytest.raises(IdentificationError, match="rig_off"):
        simulate(rig, traj, ExperimentOptions(engine="rig", periods=periods, rig_off=("gearbox",)))
