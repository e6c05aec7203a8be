"""Identification experiments on the virtual prototype: tracking runs, measurement noise, filtering, decimation.

Each excitation trajectory is tracked on the Exudyn plant
(:class:`workbench.plant.Plant`, driven directly from Python: the controller
FMU of ``workbench/control`` did not exist when this was written; switching
to the co-simulation engine only replaces :func:`simulate`) by a stiff PD loop
with feed-forward,

    tau = tau_ff(qd, dqd, ddqd) + Kp (qd - q) + Kd (dqd - dq),

``Kp = 2.5e5 N/m``, ``Kd = 2.5e4 N s/m`` (the paper's gains) and ``tau_ff``
the prototype's own inverse dynamics along the reference. The controller's
knowledge does not enter the identification: the regression uses only the
recorded ``q`` and ``tau``. The plant's ``q, dq, ddq`` at the end of a step
satisfy the equations of motion with the force held over that step, so a
record pairs each state with the force of the step that led to it.

Measurements (:func:`measure`), the choices written down:

* Gaussian noise, seeded: ``sigma_q = 1e-5 m`` on positions (an encoder of a
  few micrometres), ``sigma_tau = 1 %`` of each joint's RMS force (about 4 N
  here) on forces.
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
from workbench.robot.prototype import Prototype
from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

__all__ = [
    "ExperimentOptions",
    "NoiseOptions",
    "FilterOptions",
    "Record",
    "Samples",
    "simulate",
    "measure",
    "exact_samples",
    "trajectory_digest",
    "save_record",
    "load_record",
    "concatenate",
    "equation_mask",
]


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
    feedforward : bool
        Add the prototype's inverse dynamics along the reference.
    """

    step: float = 1e-3
    periods: float = 1.0
    kp: float = 2.5e5
    kd: float = 2.5e4
    feedforward: bool = True


@dataclass(frozen=True)
class NoiseOptions:
    """Measurement noise: ``sigma_q`` (m) and ``sigma_tau_rel`` (fraction of each joint's RMS force); seeded."""

    sigma_q: float = 1e-5
    sigma_tau_rel: float = 0.01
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
        Plant states (exact, no noise).
    tau : ndarray, shape (N, 3)
        Forces applied over the step ending at ``t``.
    qd : ndarray, shape (N, 3)
        Reference.
    meta : dict
        prototype, trajectory digest, step.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    qd: np.ndarray
    meta: dict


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


def simulate(prototype: Prototype, traj: FourierTrajectory, options: ExperimentOptions = ExperimentOptions(), name: str = "run", progress=None) -> Record:
    """Track ``traj`` on the Exudyn plant with the PD + feed-forward loop.

    Parameters
    ----------
    progress : callable, optional
        Called with the fraction done now and then.

    Raises
    ------
    IdentificationError
        When the plant fails or a slider leaves its stroke.
    """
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
    meta = {"prototype": prototype.name, "trajectory": trajectory_digest(traj), "step": h, "name": name}
    return Record(name, t[1:], q, dq, ddq, tau, qd[1:], meta)


def _check_record(record: Record) -> None:
    n = record.t.shape[0]
    for key in ("q", "dq", "ddq", "tau", "qd"):
        if getattr(record, key).shape != (n, 3):
            raise IdentificationError(f"data {record.name}: {key} has shape {getattr(record, key).shape}, expected ({n}, 3)")


def measure(record: Record, noise: NoiseOptions = NoiseOptions(), filt: FilterOptions = FilterOptions(), stream: int = 0) -> Samples:
    """Noisy measurements of a record, filtered, differentiated and decimated.

    Parameters
    ----------
    stream : int
        Index of the run, mixed into the seed so that each run has its own noise.
    """
    from scipy.signal import butter, filtfilt

    _check_record(record)
    h = float(record.meta.get("step", record.t[1] - record.t[0]))
    rng = np.random.default_rng([noise.seed, stream])
    q = record.q + rng.normal(0.0, noise.sigma_q, record.q.shape)
    rms = np.sqrt(np.mean(record.tau**2, axis=0))
    tau = record.tau + rng.normal(0.0, 1.0, record.tau.shape) * (noise.sigma_tau_rel * rms)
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
    the rigid-body model does not describe.
    """
    _check_record(record)
    h = float(record.meta.get("step", record.t[1] - record.t[0]))
    sig = [record.q, record.dq, record.ddq, record.tau]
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
    np.savez_compressed(path, t=record.t, q=record.q, dq=record.dq, ddq=record.ddq, tau=record.tau, qd=record.qd,
                        meta=np.array(json.dumps(record.meta)))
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
    except FileNotFoundError:
        raise IdentificationError(f"{path}: data file not found; simulate the data first (without --reuse-data)") from None
    except (KeyError, ValueError, OSError) as exc:
        raise IdentificationError(f"{path}: not a workbench identification data file ({exc})") from None
    if prototype is not None and meta.get("prototype") != prototype.name:
        raise IdentificationError(f"{path}: meta.prototype: data of {meta.get('prototype')!r}, expected {prototype.name!r}")
    if traj is not None and meta.get("trajectory") != trajectory_digest(traj):
        raise IdentificationError(f"{path}: meta.trajectory: data of another trajectory than the current file; simulate again")
    rec = Record(str(meta.get("name", path.stem)), meta=meta, **arrays)
    _check_record(rec)
    return rec
