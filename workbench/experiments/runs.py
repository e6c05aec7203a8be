"""Identification experiments: a trajectory tracked on the virtual prototype or the rig, recorded as a :class:`Record`.

Each excitation trajectory is run as a co-simulation scenario through the
workbench's engine (:mod:`workbench.cosim`): trajectory FMU -> controller
FMU -> plant FMU, the loop of ``scenarios/identification/pdplus.toml``
(:func:`simulate`, ``engine="cosim"``, the default). The controller is the
paper's PD+ (eq. 13) with the prototype's own ("true") model and friction
law and the paper's gains ``Kp = 2.5e5 N/m``, ``Kd = 2.5e4 N s/m``
(``controller="pd"``: the stiff PD baseline with the same gains, cheaper
per step as it evaluates no model, 1 mm tracking error instead of 0.01 mm). The
controller's knowledge does not enter the identification: the regression
uses only what the plant records, ``q`` (plant outputs ``q1..q3``) and the
forces applied to it (plant outputs ``f1..f3``, its inputs ``tau`` held
over the step). A recorded row at ``t + h`` pairs the state at ``t + h``
with the force of the step that led to it. The plant FMU has no
acceleration output: the records' exact ``ddq`` (used only by the noise-free
mode and the exact held-out error) is the central difference of the plant's
``dq``.

``engine="rig"`` runs the experiment on the rig (``models/prototypes/rig.toml``)
through its own loop and measurement chain,
``scenarios/identification/rig.toml`` (rig plant, motor-side encoder and
drive FMUs, PD+ with the rig's nominal model, Prototype 3's). The record's
``q`` and ``tau`` are then what the rig measures: the encoders' readings
(whole counts) and the forces measured from the motor currents (the drive
FMU's ``fm``, with its noise and offsets, seeded by
``ExperimentOptions.drive_seed``); its ``dq`` and ``ddq`` are the readings'
plain central differences (not used by the regression). The plant's own
states and the applied force are kept in ``Record.exact``, for the held-out
exact error only. :func:`measure` of such a record filters and
differentiates the readings as for the virtual prototypes, without a second
pass of a measurement chain.

``engine="direct"`` keeps the first implementation: :class:`workbench.plant.Plant`
driven from Python by PD plus the prototype's inverse dynamics along the
reference as feed-forward (same gains). It evaluates the model along the
reference only (the engine's PD+ evaluates the model and the forward
kinematics at the measured state every step; ``bench/identification.py``
measures both) and serves as a cross-check.

What a record then goes through (the drives' measurement chain, filtering,
decimation) is :mod:`workbench.experiments.measurement`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import IdentificationError, WorkbenchError
from workbench.experiments.measurement import RIG_CHAIN, Record, trajectory_digest
from workbench.robot.prototype import Prototype
from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

__all__ = [
    "ENGINES",
    "CONTROLLERS",
    "FMUS",
    "RIG_FMUS",
    "RIG_SWITCHES",
    "ExperimentOptions",
    "TimedRecord",
    "scenario_file",
    "rig_scenario_file",
    "simulate",
    "simulate_timed",
]


#: Modes of :func:`simulate`.
ENGINES = ("cosim", "direct", "rig")
#: Controller variants of the engine mode (the controller FMU's ``variant``).
CONTROLLERS = ("pdplus", "pd")
#: The workbench FMUs an experiment scenario uses.
FMUS = ("controller", "plant", "trajectory")
#: The workbench FMUs a rig experiment uses (the paper base's sensor stays in the rig scenario, unconnected).
RIG_FMUS = ("controller", "rig_plant", "trajectory", "encoder", "drive", "sensor")
#: The rig's effects an experiment can switch off, and the scenario keys each sets false
#: (scenarios/rig/base.toml; "quantisation" is the encoders' counts and the drives' command).
RIG_SWITCHES = {
    "elasticity": ("fmus.plant.parameters.elasticity",),
    "ripple": ("fmus.plant.parameters.ripple",),
    "payload": ("fmus.plant.parameters.payload",),
    "lag": ("fmus.drive.parameters.lag",),
    "saturation": ("fmus.drive.parameters.saturation",),
    "quantisation": ("fmus.drive.parameters.quantisation", "fmus.enc.parameters.quantisation"),
    "delay": ("fmus.drive.parameters.delay",),
    "differentiation": ("fmus.enc.parameters.differentiate",),
}


@dataclass(frozen=True)
class ExperimentOptions:
    """How a trajectory is run on the plant.

    Attributes
    ----------
    step : float
        Communication (control) step and plant internal step (s).
    periods : float
        Duration in periods of the trajectory.
    kp, kd : float
        PD gains (N/m, N s/m).
    engine : str
        ``"cosim"``: a scenario through :mod:`workbench.cosim` (default);
        ``"direct"``: the plant driven from Python; ``"rig"``: the rig's loop
        and measurement chain (``scenarios/identification/rig.toml``).
    controller : str
        Engine mode: ``"pdplus"`` (PD+ with the prototype's true model) or ``"pd"``.
    feedforward : bool
        Direct mode: add the prototype's inverse dynamics along the reference.
    fmu_dir : str or None
        Engine mode: where the workbench's FMUs are; default
        :func:`workbench.fmu.builder.default_fmu_dir`.
    build : bool
        Engine mode: build them there when missing or outdated.
    drive_seed : int
        Rig: seed of the drives' current noise and offsets (the identification seed).
    drive_stream : int
        Rig: the run's own white-noise stream (0: the seed's generator; the
        offsets are the seed's in every stream).
    rig_off : tuple of str
        Rig: effects switched off in the experiments (keys of
        :data:`RIG_SWITCHES`; empty: the whole rig).
    drives : str
        Engine mode: a drives file for the plant (its current sensors'
        offsets, :mod:`workbench.plant.drives`); empty: ideal drives.
    """

    step: float = 1e-3
    periods: float = 1.0
    kp: float = 2.5e5
    kd: float = 2.5e4
    engine: str = "cosim"
    controller: str = "pdplus"
    feedforward: bool = True
    fmu_dir: str | None = None
    build: bool = True
    drive_seed: int = 0
    drive_stream: int = 0
    rig_off: tuple[str, ...] = ()
    drives: str = ""

    def describe(self) -> str:
        """One line for the provenance of a model."""
        if self.engine == "rig":
            return (f"the rig's loop: PD+ (eq. 13) with the rig's nominal model (Prototype 3), Kp = {self.kp:g} N/m, "
                    f"Kd = {self.kd:g} N s/m, step {self.step:g} s; rig plant, encoder and drive FMUs "
                    "(scenarios/identification/rig.toml); regression on the encoders' readings and the forces "
                    f"measured from current (drive seed {self.drive_seed})"
                    + (f"; effects off: {', '.join(self.rig_off)}" if self.rig_off else ""))
        if self.engine == "cosim":
            law = "PD+ (eq. 13) with the prototype's true model" if self.controller == "pdplus" else "PD"
            return (f"{law}, Kp = {self.kp:g} N/m, Kd = {self.kd:g} N s/m, step {self.step:g} s; "
                    "co-simulation engine (trajectory, controller and plant FMUs, scenarios/identification/pdplus.toml)")
        ff = " + inverse-dynamics feed-forward" if self.feedforward else ""
        return f"PD{ff}, Kp = {self.kp:g} N/m, Kd = {self.kd:g} N s/m, step {self.step:g} s; Plant driven from Python"


def scenario_file() -> Path:
    """The base scenario of an identification experiment, ``scenarios/identification/pdplus.toml``."""
    from workbench.robot.prototype import scenarios_dir

    return scenarios_dir() / "identification" / "pdplus.toml"


def rig_scenario_file() -> Path:
    """The base scenario of an identification experiment on the rig, ``scenarios/identification/rig.toml``."""
    return scenario_file().parent / "rig.toml"


def simulate(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions = ExperimentOptions(), name: str = "run", progress=None) -> Record:
    """Track ``traj`` on the virtual prototype and record ``q``, ``dq`` and the applied forces.

    Parameters
    ----------
    progress : callable, optional
        Called with the fraction done now and then.

    Raises
    ------
    IdentificationError
        Unknown engine or controller, the plant or an FMU fails, or a slider
        leaves its stroke.
    """
    if options.engine not in ENGINES:
        raise IdentificationError(f"experiment options: engine {options.engine!r}, expected one of {', '.join(ENGINES)}")
    if options.engine == "direct":
        return _simulate_direct(prototype, traj, options, name, progress)
    if options.controller not in CONTROLLERS:
        raise IdentificationError(f"experiment options: controller {options.controller!r}, expected one of {', '.join(CONTROLLERS)}")
    if options.engine == "rig":
        return _simulate_rig(prototype, traj, options, name, progress)
    return _simulate_cosim(prototype, traj, options, name, progress)


@dataclass(frozen=True)
class TimedRecord:
    """A run's record, the wall and CPU time its process spent on it (s), and that process's id."""

    record: Record
    wall_time_s: float
    cpu_time_s: float = 0.0
    pid: int = 0


def simulate_timed(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions = ExperimentOptions(),
                   name: str = "run") -> TimedRecord:
    """:func:`simulate`, timed: the task a pool of simulation workers runs (:func:`workbench.experiments.data.submit_runs`)."""
    import os
    import time

    t0, c0 = time.perf_counter(), time.process_time()
    record = simulate(prototype, traj, options, name)
    return TimedRecord(record, time.perf_counter() - t0, time.process_time() - c0, os.getpid())


def _simulate_cosim(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions, name: str, progress) -> Record:
    h = options.step
    n = int(round(options.periods * traj.period / h))
    ref = prototype.source or prototype.name
    overrides: dict[str, Any] = {
        "name": f"ident-{name}-{prototype.name}", "stop": n * h, "step": h,
        "fmus.ctrl.parameters.variant": options.controller,
        "fmus.ctrl.parameters.prototype": ref,
        "fmus.plant.parameters.prototype": ref,
        "fmus.plant.parameters.internal_step": h,
        **_gains(options),
    }
    if options.drives:  # the drives of the identification seed (their current-sensor offsets)
        overrides["fmus.plant.parameters.drives"] = str(Path(options.drives).resolve())
    result = _run_generated(prototype, name, scenario_file(), overrides, options, progress, trajectory=traj)
    col = {nm: j for j, nm in enumerate(result.names)}

    def cols(prefix: str) -> np.ndarray:
        return result.data[1:, [col[f"{prefix}{i}"] for i in (1, 2, 3)]].copy()

    t = np.asarray(result.time[1:], dtype=float)
    q, dq, qd = cols("plant.q"), cols("plant.dq"), cols("traj.qd")
    meta = {"prototype": prototype.name, "trajectory": trajectory_digest(traj), "step": h, "name": name,
            "engine": "cosim", "controller": options.controller,
            "tracking_rms_mm": float(1e3 * np.sqrt(np.mean((q - qd) ** 2)))}
    return Record(name, t, q, dq, np.gradient(dq, h, axis=0), cols("plant.f"), qd, meta)


def _gains(options: ExperimentOptions) -> dict[str, float]:
    """The controller's gains as scenario overrides (``Kp1..3``, ``Kd1..3``)."""
    out: dict[str, float] = {}
    for i in (1, 2, 3):
        out[f"fmus.ctrl.parameters.Kp{i}"] = options.kp
        out[f"fmus.ctrl.parameters.Kd{i}"] = options.kd
    return out


def _run_generated(prototype: Prototype, name: str, base: Path, overrides: dict[str, Any], options: ExperimentOptions,
                   progress, trajectory: FourierTrajectory | None = None):
    """Run ``base`` with ``overrides`` (:func:`~workbench.cosim.scenario_file.load_scenario`); return the master's result.

    ``trajectory``, when given, is written to a temporary trajectory file that the
    trajectory FMU's ``trajectory_file`` names.
    """
    import tempfile

    from workbench.cosim.master import MasterOptions
    from workbench.cosim.execution import simulate_scenario
    from workbench.cosim.scenario_file import load_scenario
    from workbench.fmi.extract import temp_prefix

    with tempfile.TemporaryDirectory(prefix=temp_prefix("ident")) as tmp:
        if trajectory is not None:
            tfile = Path(tmp) / f"{name}.toml"
            tfile.write_text(trajectory_to_toml(trajectory))
            overrides = {**overrides, "fmus.traj.parameters.trajectory_file": f"file:{tfile}"}
        try:
            scenario = load_scenario(base, overrides=overrides)
            cb = (lambda t, stop, wall: progress(t / stop)) if progress is not None else None
            mopts = MasterOptions(fmu_dir=Path(options.fmu_dir) if options.fmu_dir else None, build_missing=options.build,
                                  progress=cb, progress_every=1000)
            result = simulate_scenario(scenario, mopts)
        except WorkbenchError as exc:
            raise IdentificationError(f"experiment {name} on {prototype.name}: {exc}") from None
    if not result.ok:
        raise IdentificationError(f"experiment {name} on {prototype.name}: the co-simulation failed at "
                                  f"t = {result.simulated_time_s:.4g} s: {result.error}")
    return result


def _simulate_rig(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions, name: str, progress) -> Record:
    """One experiment through the rig's loop; the record holds what the rig measures (see the module)."""
    h = options.step
    n = int(round(options.periods * traj.period / h))
    if n < 3:
        raise IdentificationError(f"experiment {name}: {n} steps are too few")
    ref = prototype.source or prototype.name
    unknown = [e for e in options.rig_off if e not in RIG_SWITCHES]
    if unknown:
        raise IdentificationError(f"experiment options: rig_off {unknown[0]!r}, expected some of {', '.join(RIG_SWITCHES)}")
    rig = "file:" + str(Path(ref).resolve())
    overrides: dict[str, Any] = {
        "name": f"ident-{name}-{prototype.name}", "stop": n * h, "step": h,
        "fmus.ctrl.parameters.variant": options.controller,
        "fmus.plant.parameters.prototype": rig,
        "fmus.enc.parameters.rig": rig,
        "fmus.drive.parameters.rig": rig,
        "fmus.drive.parameters.seed": int(options.drive_seed),
        "fmus.drive.parameters.stream": int(options.drive_stream),
        "fmus.plant.parameters.internal_step": h,
        **_gains(options),
        **{key: False for e in options.rig_off for key in RIG_SWITCHES[e]},
    }
    result = _run_generated(prototype, name, rig_scenario_file(), overrides, options, progress, trajectory=traj)
    col = {nm: j for j, nm in enumerate(result.names)}

    def cols(prefix: str, rows: slice) -> np.ndarray:
        try:
            return result.data[rows, [col[f"{prefix}{i}"] for i in (1, 2, 3)]].copy()
        except KeyError as exc:
            raise IdentificationError(f"experiment {name}: {rig_scenario_file()} does not record {exc}") from None

    # Row k holds the outputs after the step to t_k: the encoders' reading of t_(k-1) (they run first) and the
    # current at t_k. A controller's log at its tick k pairs the reading of t_k (row k + 1) with the current at t_k.
    now, nxt = slice(1, n), slice(2, n + 1)
    t = np.asarray(result.time[now], dtype=float)
    q, fm = cols("enc.q", nxt), cols("drive.fm", now)
    qx, dqx, f, qd = cols("plant.q", now), cols("plant.dq", now), cols("drive.f", now), cols("traj.qd", now)
    dq = np.gradient(q, h, axis=0)
    meta = {"prototype": prototype.name, "trajectory": trajectory_digest(traj), "step": h, "name": name,
            "engine": "rig", "controller": options.controller, "measured": RIG_CHAIN,
            "drive_seed": int(options.drive_seed), "drive_stream": int(options.drive_stream),
            "rig_off": sorted(options.rig_off),
            "tracking_rms_mm": float(1e3 * np.sqrt(np.mean((qx - qd) ** 2)))}
    exact = {"q": qx, "dq": dqx, "ddq": np.gradient(dqx, h, axis=0), "tau": f}
    return Record(name, t, q, dq, np.gradient(dq, h, axis=0), fm, qd, meta, exact)


def _simulate_direct(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions, name: str, progress) -> Record:
    from workbench.plant import Plant
    from workbench.robot import dynamics as dyn

    h = options.step
    n = int(round(options.periods * traj.period / h))
    t = np.arange(n + 1) * h
    qd, dqd, ddqd = (x.T for x in traj.evaluate(t))
    tff = dyn.inverse_dynamics(prototype, qd, dqd, ddqd) if options.feedforward else np.zeros_like(qd)
    plant = Plant(prototype)
    q = np.empty((n, 3))
    dq = np.empty((n, 3))
    ddq = np.empty((n, 3))
    tau = np.empty((n, 3))
    try:
        out = plant.reset(q0=qd[0])
        for k in range(n):
            u = tff[k] + options.kp * (qd[k] - out.q) + options.kd * (dqd[k] - out.dq)
            out = plant.step(u, h)
            q[k], dq[k], ddq[k], tau[k] = out.q, out.dq, out.ddq, u
            if progress is not None and k % 1000 == 0:
                progress(k / n)
    except WorkbenchError as exc:
        raise IdentificationError(f"experiment {name} on {prototype.name}: {exc}") from None
    finally:
        plant.close()
    meta = {"prototype": prototype.name, "trajectory": trajectory_digest(traj), "step": h, "name": name,
            "engine": "direct", "controller": "pd+feedforward" if options.feedforward else "pd"}
    return Record(name, t[1:], q, dq, ddq, tau, qd[1:], meta)
