"""Identification experiments on the virtual prototype: tracking runs, measurement noise, filtering, decimation.

Each excitation trajectory is run as a co-simulation scenario through the
workbench's engine (:mod:`workbench.cosim`): trajectory FMU -> controller
FMU -> plant FMU, the loop of ``scenarios/identification/pdplus.toml``
(:func:`simulate`, ``engine="cosim"``, the default). The controller is the
paper's PD+ (eq. 13) with the prototype's own ("true") model and friction
law and the paper's gains ``Kp = 2.5e5 N/m``, ``Kd = 2.5e4 N s/m``
(``controller="pd"``: the stiff PD baseline with the same gains, about
twice as fast to simulate, 1 mm tracking error instead of 0.01 mm). The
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
reference as feed-forward (same gains). It is about 3x faster than the
engine with PD+ (the controller FMU evaluates the model and the forward
kinematics at the measured state every step) and serves as a cross-check.

Measurements (:func:`measure`), the choices written down: the measurement
chain of a real drive, its levels from the prototype file's ``[measurement]``
table (:class:`~workbench.robot.prototype.MeasurementChain`, each value with
its source there), all scaled by one ``level`` (1: as stated; the noise
sweep varies it):

* the slider position is the motor encoder's count times the lead per count
  (1.25 um for the paper's prototypes): the plant's exact position rounded
  to that step;
* velocities and accelerations are not measured: they come from filtered
  differentiation of the quantised position (below);
* the force is the one the motor current gives: the applied force plus
  seeded white noise (``current_noise`` of the rated force) plus a constant
  offset per drive (``current_offset`` of the rated force, standard
  deviation of a Gaussian draw made once per seed: the same drives run all
  the experiments of one identification).
* Zero-phase low-pass filter: 4th-order Butterworth, cut-off 15 Hz, applied
  forwards and backwards (``scipy.signal.filtfilt``) to the positions; ``dq``
  and ``ddq`` by central differences (``numpy.gradient``) of the filtered
  positions. The forces pass through the same filter (parallel filtering), so
  that both sides of ``W beta = tau`` see the same distortion. The excitation
  lies below 0.5 Hz, far inside the pass band. The cut-off trades noise in
  ``ddq`` (errors in the regressor bias the estimate towards zero; it grows
  as ``fc^2.5``) against the smearing of the Coulomb force's jump at
  velocity reversals, which filtering cannot treat as linear: equations of a
  joint slower than ``min_speed = 0.03 m/s`` are left out of the regression
  (:func:`equation_mask`). At 10 Hz the smearing still biased the forces by
  about 0.6 N above 0.03 m/s, at 15-20 Hz by 0.1-0.2 N.
* The first and last 0.2 s are dropped (filter edge effects), then every
  10th sample is kept (1 kHz to 100 Hz): the filter is the anti-alias filter,
  and decimation thins the correlation of the filtered residuals.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import IdentificationError, WorkbenchError
from workbench.robot.prototype import MeasurementChain, Prototype
from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

__all__ = [
    "ENGINES",
    "CONTROLLERS",
    "FMUS",
    "RIG_FMUS",
    "RIG_CHAIN",
    "RIG_SWITCHES",
    "rig_scenario_file",
    "ExperimentOptions",
    "scenario_file",
    "NoiseOptions",
    "FilterOptions",
    "Record",
    "Samples",
    "simulate",
    "measure",
    "drive_readings",
    "exact_samples",
    "trajectory_digest",
    "save_record",
    "load_record",
    "concatenate",
    "equation_mask",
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
#: The record's ``meta["measured"]`` of a rig experiment: its q and tau went through the rig's own chain.
RIG_CHAIN = "rig"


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
        :func:`workbench.fmu.build.default_fmu_dir`.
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


@dataclass(frozen=True)
class NoiseOptions:
    """The measurement chain's scale and seed.

    Attributes
    ----------
    level : float
        Multiplier of every level of the prototype's measurement chain (encoder
        step, current noise, current offset); 0 measures exactly.
    seed : int
        Seed of the noise and of the drives' offsets.
    """

    level: float = 1.0
    seed: int = 0


@dataclass(frozen=True)
class FilterOptions:
    """Zero-phase Butterworth low-pass, differentiation and decimation."""

    cutoff: float = 15.0
    order: int = 4
    decimate: int = 10
    trim: float = 0.2
    min_speed: float = 0.03


@dataclass(frozen=True)
class Record:
    """One simulated run: the plant's states and the applied forces at every step.

    Attributes
    ----------
    name : str
    t : ndarray, shape (N,)
    q, dq, ddq : ndarray, shape (N, 3)
        Plant states (exact, no noise; engine mode: ``ddq`` is the central
        difference of ``dq``).
    tau : ndarray, shape (N, 3)
        Forces applied over the step ending at ``t``.
    qd : ndarray, shape (N, 3)
        Reference.
    meta : dict
        prototype, trajectory digest, step, engine, controller; a rig
        experiment's ``measured`` is :data:`RIG_CHAIN`.
    exact : dict or None
        A rig experiment: the plant's own ``q, dq, ddq`` and the applied
        force ``tau`` (keys of those names) at the same times, while ``q`` and
        ``tau`` above are the rig's measurements. None otherwise (the fields
        above are exact).
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    qd: np.ndarray
    meta: dict
    exact: dict | None = None

    @property
    def measured(self) -> bool:
        """Whether ``q`` and ``tau`` are a rig's own measurements (no chain is to be applied to them)."""
        return self.meta.get("measured") == RIG_CHAIN


@dataclass(frozen=True)
class Samples:
    """Identification samples: ``q, dq, ddq, tau`` of shape (N, 3) at times ``t``."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray

    @property
    def size(self) -> int:
        """Number of samples."""
        return self.t.shape[0]


def trajectory_digest(traj: FourierTrajectory) -> str:
    """A short hash of a trajectory's coefficients (data files record it)."""
    return hashlib.sha256(trajectory_to_toml(traj).encode()).hexdigest()[:16]


def scenario_file() -> Path:
    """The base scenario of an identification experiment, ``scenarios/identification/pdplus.toml``."""
    from workbench.robot.prototype import models_dir

    return models_dir().parent / "scenarios" / "identification" / "pdplus.toml"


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


def _simulate_cosim(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions, name: str, progress) -> Record:
    import tempfile

    from workbench.cosim.master import MasterOptions
    from workbench.cosim.run import run_scenario
    from workbench.cosim.scenario import load_scenario

    h = options.step
    n = int(round(options.periods * traj.period / h))
    ref = prototype.source or prototype.name
    gains = "\n".join(f"fmus.ctrl.parameters.Kp{i} = {options.kp!r}\nfmus.ctrl.parameters.Kd{i} = {options.kd!r}" for i in (1, 2, 3))
    with tempfile.TemporaryDirectory(prefix="wb-ident-") as tmp:
        tfile = Path(tmp) / f"{name}.toml"
        tfile.write_text(trajectory_to_toml(traj))
        sfile = Path(tmp) / "scenario.toml"
        sfile.write_text(
            f"extends = {json.dumps(str(scenario_file()))}\n"
            f"name = {json.dumps(f'ident-{name}-{prototype.name}')}\n"
            f"stop = {n * h!r}\nstep = {h!r}\n"
            f"fmus.ctrl.parameters.variant = {json.dumps(options.controller)}\n"
            f"fmus.ctrl.parameters.prototype = {json.dumps(ref)}\n"
            f"fmus.plant.parameters.prototype = {json.dumps(ref)}\n"
            f"fmus.plant.parameters.internal_step = {h!r}\n"
            f"fmus.traj.parameters.trajectory_file = {json.dumps('file:' + str(tfile))}\n"
            f"{gains}\n")
        try:
            scenario = load_scenario(sfile)
            cb = (lambda t, stop, wall: progress(t / stop)) if progress is not None else None
            mopts = MasterOptions(fmu_dir=Path(options.fmu_dir) if options.fmu_dir else None, build_missing=options.build,
                                  progress=cb, progress_every=1000)
            result = run_scenario(scenario, mopts)
        except WorkbenchError as exc:
            raise IdentificationError(f"experiment {name} on {prototype.name}: {exc}") from None
    if not result.ok:
        raise IdentificationError(f"experiment {name} on {prototype.name}: the co-simulation failed at "
                                  f"t = {result.simulated_time_s:.4g} s: {result.error}")
    col = {nm: j for j, nm in enumerate(result.names)}

    def cols(prefix: str) -> np.ndarray:
        return result.data[1:, [col[f"{prefix}{i}"] for i in (1, 2, 3)]].copy()

    t = np.asarray(result.time[1:], dtype=float)
    q, dq, qd = cols("plant.q"), cols("plant.dq"), cols("traj.qd")
    meta = {"prototype": prototype.name, "trajectory": trajectory_digest(traj), "step": h, "name": name,
            "engine": "cosim", "controller": options.controller,
            "tracking_rms_mm": float(1e3 * np.sqrt(np.mean((q - qd) ** 2)))}
    return Record(name, t, q, dq, np.gradient(dq, h, axis=0), cols("plant.f"), qd, meta)


def _run_generated(prototype: Prototype, name: str, base: Path, lines: str, options: ExperimentOptions, progress):
    """Run a generated scenario that extends ``base``; return the master's result."""
    import tempfile

    from workbench.cosim.master import MasterOptions
    from workbench.cosim.run import run_scenario
    from workbench.cosim.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="wb-ident-") as tmp:
        sfile = Path(tmp) / "scenario.toml"
        sfile.write_text(f"extends = {json.dumps(str(base))}\n" + lines.replace("{tmp}", tmp))
        try:
            scenario = load_scenario(sfile)
            cb = (lambda t, stop, wall: progress(t / stop)) if progress is not None else None
            mopts = MasterOptions(fmu_dir=Path(options.fmu_dir) if options.fmu_dir else None, build_missing=options.build,
                                  progress=cb, progress_every=1000)
            result = run_scenario(scenario, mopts)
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
    gains = "\n".join(f"fmus.ctrl.parameters.Kp{i} = {options.kp!r}\nfmus.ctrl.parameters.Kd{i} = {options.kd!r}" for i in (1, 2, 3))
    unknown = [e for e in options.rig_off if e not in RIG_SWITCHES]
    if unknown:
        raise IdentificationError(f"experiment options: rig_off {unknown[0]!r}, expected some of {', '.join(RIG_SWITCHES)}")
    gains += "".join(f"\n{key} = false" for e in options.rig_off for key in RIG_SWITCHES[e])
    tname = f"{name}.toml"
    lines = (f"name = {json.dumps(f'ident-{name}-{prototype.name}')}\n"
             f"stop = {n * h!r}\nstep = {h!r}\n"
             f"fmus.ctrl.parameters.variant = {json.dumps(options.controller)}\n"
             f"fmus.plant.parameters.prototype = {json.dumps('file:' + str(Path(ref).resolve()))}\n"
             f"fmus.enc.parameters.rig = {json.dumps('file:' + str(Path(ref).resolve()))}\n"
             f"fmus.drive.parameters.rig = {json.dumps('file:' + str(Path(ref).resolve()))}\n"
             f"fmus.drive.parameters.seed = {int(options.drive_seed)}\n"
             f"fmus.drive.parameters.stream = {int(options.drive_stream)}\n"
             f"fmus.plant.parameters.internal_step = {h!r}\n"
             f"fmus.traj.parameters.trajectory_file = {json.dumps('file:{tmp}/' + tname)}\n"
             f"{gains}\n")
    import tempfile

    with tempfile.TemporaryDirectory(prefix="wb-ident-traj-") as tdir:
        (Path(tdir) / tname).write_text(trajectory_to_toml(traj))
        result = _run_generated(prototype, name, rig_scenario_file(), lines.replace("{tmp}", tdir), options, progress)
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


def _check_record(record: Record) -> None:
    n = record.t.shape[0]
    for key in ("q", "dq", "ddq", "tau", "qd"):
        if getattr(record, key).shape != (n, 3):
            raise IdentificationError(f"data {record.name}: {key} has shape {getattr(record, key).shape}, expected ({n}, 3)")


def drive_readings(record: Record, chain: MeasurementChain, noise: NoiseOptions = NoiseOptions(),
                   stream: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """What the drives read during a run, before any filtering: encoder positions and forces from current.

    Returns
    -------
    q : ndarray, shape (N, 3)
        The plant's positions rounded to whole encoder steps (``level`` times
        the chain's step; exact at level 0).
    tau : ndarray, shape (N, 3)
        The applied forces plus white noise and a constant offset per drive
        (drawn from the seed alone, so the same in every run of that seed).
    """
    _check_record(record)
    if record.measured:
        raise IdentificationError(f"data {record.name}: measured on the rig already; a second measurement chain "
                                  "would measure the measurements")
    if not noise.level >= 0:
        raise IdentificationError(f"measurement: level {noise.level!r}, expected a number >= 0")
    rng = np.random.default_rng([noise.seed, stream])
    offsets = np.random.default_rng([noise.seed, 1_000_003]).normal(0.0, 1.0, 3)
    step = noise.level * chain.position_step
    q = np.round(record.q / step) * step if step > 0 else record.q.copy()
    f_rated = chain.rated_force
    tau = (record.tau + rng.normal(0.0, 1.0, record.tau.shape) * (noise.level * chain.current_noise * f_rated)
           + offsets * (noise.level * chain.current_offset * f_rated))
    return q, tau


def measure(record: Record, chain: MeasurementChain, noise: NoiseOptions = NoiseOptions(),
            filt: FilterOptions = FilterOptions(), stream: int = 0) -> Samples:
    """Measurements of a record through a drive's measurement chain, filtered, differentiated and decimated.

    A rig experiment's record (``record.measured``) holds the rig's own
    readings already: they are filtered, differentiated and decimated as
    they are, and ``chain``, the noise seed and ``stream`` are not used.

    Parameters
    ----------
    chain : MeasurementChain
        The prototype's encoder and current measurement.
    noise : NoiseOptions
        Scale of the chain and seed.
    stream : int
        Index of the run, mixed into the seed so that each run has its own
        white noise (the drives' offsets are the same for every run of a seed).

    Raises
    ------
    IdentificationError
        A negative level, a cut-off outside the band, or too few samples.
    """
    from scipy.signal import butter, filtfilt

    h = float(record.meta.get("step", record.t[1] - record.t[0]))
    if record.measured:
        _check_record(record)
        if noise.level != 1.0:
            raise IdentificationError(f"measurement: level {noise.level!r} for data {record.name} measured on the rig: "
                                      "the rig's chain is its own (its file's levels); expected level 1")
        q, tau = record.q, record.tau
    else:
        q, tau = drive_readings(record, chain, noise, stream)
    nyq = 0.5 / h
    if not 0 < filt.cutoff < nyq:
        raise IdentificationError(f"filter cut-off {filt.cutoff} Hz must lie in (0, {nyq:g}) Hz")
    b, a = butter(filt.order, filt.cutoff / nyq)
    if record.t.shape[0] < 10 * (filt.order + 1) * 3:
        raise IdentificationError(f"data {record.name}: {record.t.shape[0]} samples are too few to filter")
    qf = filtfilt(b, a, q, axis=0)
    dq = np.gradient(qf, h, axis=0)
    ddq = np.gradient(dq, h, axis=0)
    tf = filtfilt(b, a, tau, axis=0)
    return _trim_decimate(record.t, qf, dq, ddq, tf, h, filt)


def exact_samples(record: Record, filt: FilterOptions = FilterOptions(), filtered: bool = False) -> Samples:
    """Noise-free samples: the plant's own ``q, dq, ddq`` and the applied forces, decimated.

    With ``filtered`` all four pass through the zero-phase low-pass filter
    (parallel filtering): it removes the plant's small step-to-step chatter
    (about 1 N, alternating at the step rate) near velocity reversals, which
    the rigid-body model does not describe. A rig experiment's exact signals
    are the plant's own states and applied forces (``record.exact``).
    """
    _check_record(record)
    h = float(record.meta.get("step", record.t[1] - record.t[0]))
    src = record.exact if record.exact is not None else {k: getattr(record, k) for k in ("q", "dq", "ddq", "tau")}
    sig = [src["q"], src["dq"], src["ddq"], src["tau"]]
    if filtered:
        from scipy.signal import butter, filtfilt

        b, a = butter(filt.order, filt.cutoff / (0.5 / h))
        sig = [filtfilt(b, a, x, axis=0) for x in sig]
    return _trim_decimate(record.t, *sig, h, filt)


def _trim_decimate(t, q, dq, ddq, tau, h, filt: FilterOptions) -> Samples:
    k = int(round(filt.trim / h))
    sl = slice(k, t.shape[0] - k, max(1, filt.decimate))
    return Samples(t[sl], q[sl], dq[sl], ddq[sl], tau[sl])


def equation_mask(samples: Samples, filt: FilterOptions = FilterOptions()) -> np.ndarray:
    """Equations (sample, joint) fit for the regression: the joint moves faster than ``filt.min_speed``."""
    return np.abs(samples.dq) >= filt.min_speed


def concatenate(samples: list[Samples]) -> Samples:
    """Stack the samples of several runs."""
    if not samples:
        raise IdentificationError("no identification data")
    return Samples(*(np.concatenate([getattr(s, f) for s in samples]) for f in ("t", "q", "dq", "ddq", "tau")))


def save_record(record: Record, path: str | Path) -> Path:
    """Write a record as ``.npz`` (arrays plus the metadata as JSON)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = {f"exact_{k}": v for k, v in (record.exact or {}).items()}
    np.savez_compressed(path, t=record.t, q=record.q, dq=record.dq, ddq=record.ddq, tau=record.tau, qd=record.qd,
                        meta=np.array(json.dumps(record.meta)), **extra)
    return path


def load_record(path: str | Path, prototype: Prototype | None = None, traj: FourierTrajectory | None = None) -> Record:
    """Read a record and check that it belongs to ``prototype`` and ``traj``.

    Raises
    ------
    IdentificationError
        Missing or unreadable file, missing arrays, or data of another
        prototype or trajectory.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in ("t", "q", "dq", "ddq", "tau", "qd")}
            meta = json.loads(str(data["meta"]))
            exact = {k: data[f"exact_{k}"] for k in ("q", "dq", "ddq", "tau")} if "exact_q" in data.files else None
    except FileNotFoundError:
        raise IdentificationError(f"{path}: data file not found; simulate the data first (without --reuse-data)") from None
    except (KeyError, ValueError, OSError) as exc:
        raise IdentificationError(f"{path}: not a workbench identification data file ({exc})") from None
    if prototype is not None and meta.get("prototype") != prototype.name:
        raise IdentificationError(f"{path}: meta.prototype: data of {meta.get('prototype')!r}, expected {prototype.name!r}")
    if traj is not None and meta.get("trajectory") != trajectory_digest(traj):
        raise IdentificationError(f"{path}: meta.trajectory: data of another trajectory than the current file; simulate again")
    rec = Record(str(meta.get("name", path.stem)), meta=meta, exact=exact, **arrays)
    _check_record(rec)
    return rec
