"""The drives' measurement chain and the signal processing of an identification record.

A :class:`Record` is one run of :mod:`workbench.experiments.runs` (or one read back from its
``.npz``); :func:`measure` turns it into the :class:`Samples` the regression uses.

Measurements (:func:`measure`), the choices written down: the measurement
chain of a real drive, its levels from the prototype file's ``[measurement]``
table (:class:`~workbench.robot.prototype.MeasurementChain`, each value with
its source there); the encoder step and the white noise scaled by one
``level`` (1: as stated; the noise sweep varies it), the offset by its own
``offset_level`` (1: as stated; fixed in the sweep):

* the slider position is the motor encoder's count times the lead per count
  (1.25 um for the paper's prototypes): the plant's exact position rounded
  to that step;
* velocities and accelerations are not measured: they come from filtered
  differentiation of the quantised position (below);
* the force is the one the motor current gives: the applied force plus
  seeded white noise (``current_noise`` of the rated force) plus a constant
  offset per drive (``current_offset`` of the rated force, standard
  deviation of a Gaussian draw made once per seed: the same drives run all
  the experiments of one identification, :func:`drive_offsets`). The chain
  is one chain: the offset is the current sensor's, which the drive's
  current loop regulates against, so the force the drive produces in a
  control loop is its command less the same offset (the study gives the
  plant those drives; :mod:`workbench.plant.drives` says why, and why the
  offset cannot be estimated as a parameter on this robot).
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

from workbench.errors import IdentificationError
from workbench.robot.prototype import MeasurementChain, Prototype
from workbench.robot.trajectory import FourierTrajectory, trajectory_to_toml

__all__ = [
    "RIG_CHAIN",
    "NoiseOptions",
    "FilterOptions",
    "Record",
    "Samples",
    "measure",
    "drive_readings",
    "drive_offsets",
    "exact_samples",
    "trajectory_digest",
    "save_record",
    "load_record",
    "concatenate",
    "equation_mask",
]

#: The record's ``meta["measured"]`` of a rig experiment: its q and tau went through the rig's own chain.
RIG_CHAIN = "rig"


@dataclass(frozen=True)
class NoiseOptions:
    """The measurement chain's scale and seed.

    Attributes
    ----------
    level : float
        Multiplier of the encoder step and the current noise of the
        prototype's measurement chain; 0: exact positions, no white noise.
    seed : int
        Seed of the noise and of the drives' offsets.
    offset_level : float
        Multiplier of the current sensors' offset (its own axis: the offset
        is a property of the drives that also control, not noise; the sweep
        keeps it at 1).
    """

    level: float = 1.0
    seed: int = 0
    offset_level: float = 1.0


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


def _check_record(record: Record) -> None:
    n = record.t.shape[0]
    for key in ("q", "dq", "ddq", "tau", "qd"):
        if getattr(record, key).shape != (n, 3):
            raise IdentificationError(f"data {record.name}: {key} has shape {getattr(record, key).shape}, expected ({n}, 3)")


def drive_offsets(chain: MeasurementChain, noise: NoiseOptions = NoiseOptions()) -> np.ndarray:
    """The three current-sensor offsets (N) of the drives of a seed: drawn from the seed alone, scaled by ``offset_level``."""
    if not noise.offset_level >= 0:
        raise IdentificationError(f"measurement: offset level {noise.offset_level!r}, expected a number >= 0")
    draw = np.random.default_rng([noise.seed, 1_000_003]).normal(0.0, 1.0, 3)
    return draw * (noise.offset_level * chain.current_offset * chain.rated_force)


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
        (:func:`drive_offsets`: the same in every run of that seed).
    """
    _check_record(record)
    if record.measured:
        raise IdentificationError(f"data {record.name}: measured on the rig already; a second measurement chain "
                                  "would measure the measurements")
    if not noise.level >= 0:
        raise IdentificationError(f"measurement: level {noise.level!r}, expected a number >= 0")
    rng = np.random.default_rng([noise.seed, stream])
    offsets = drive_offsets(chain, noise)
    step = noise.level * chain.position_step
    q = np.round(record.q / step) * step if step > 0 else record.q.copy()
    f_rated = chain.rated_force
    tau = record.tau + rng.normal(0.0, 1.0, record.tau.shape) * (noise.level * chain.current_noise * f_rated) + offsets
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
    return _trim_decimate(record.t, sig[0], sig[1], sig[2], sig[3], h, filt)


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
