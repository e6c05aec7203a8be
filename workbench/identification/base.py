"""Base parameters of the 3-PRS: which combinations of the 79 physical parameters the forces determine.

The regressor ``W`` of :mod:`workbench.robot.dynamics` is stacked over random
samples ``(q, dq, ddq)`` across the workspace; a QR decomposition with column
pivoting of the column-normalised stack gives its numerical rank ``r`` (the
diagonal of ``R`` drops by more than ``tolerance`` relative to its first
entry). ``r`` independent columns are then chosen in a readable preference
order (platform, rods, actuators, friction, sliders; pivoted QR decides the
rank, the order only which of equivalent columns is kept), and the remaining
ones are expressed on them, ``W_d = W_i K``. Each base parameter is then

    beta_k = phi_{i_k} + sum_j K[k, j] phi_{d_j},

a named linear combination of physical parameters; it multiplies column
``i_k`` of the regressor, so a base model is a
:class:`workbench.robot.dynamic_model.DynamicModel`, and its true value follows from a
prototype file.

With a simplification (:mod:`.simplification`, the step of Fig. 1 after the
base parameters) the same search runs on the simplified regressor ``W T``:
a base parameter then multiplies a weighted sum of regressor columns (its
:attr:`BaseParameters.basis` row), and its combination is written on the
standard parameters through ``psi = S phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from workbench.errors import IdentificationError, WorkspaceError
from workbench.identification.simplification import SimplificationOptions, simplification
from workbench.robot import dynamics as dyn
from workbench.robot import kinematics as kin
from workbench.robot.dynamic_model import format_combination
from workbench.robot.prototype import Geometry, Prototype

__all__ = ["BaseOptions", "BaseParameters", "random_samples", "preference_order", "find_base_parameters", "base_parameters"]


@dataclass(frozen=True)
class BaseOptions:
    """How the base parameters are found.

    Attributes
    ----------
    n_samples : int
        Random samples ``(q, dq, ddq)`` stacked (each gives 3 rows).
    seed : int
        Seed of the sampling.
    tolerance : float
        Rank threshold: a pivoted-QR diagonal entry below ``tolerance`` times
        the first one counts as zero (columns normalised first). The gap in the
        3-PRS is from about 4e-3 to 1e-16, so anything in 1e-12 .. 1e-5 gives
        the same rank.
    margin : float
        Distance of the sampled slider positions from the stroke ends (m).
    max_speed, max_acceleration : float
        Bounds of the uniformly sampled velocities (m/s) and accelerations (m/s^2).
    coefficient_digits : int
        Significant digits kept in the combinations (coefficients below
        ``1e-9`` are dropped: numerical zeros).
    """

    n_samples: int = 300
    seed: int = 0
    tolerance: float = 1e-8
    margin: float = 0.05
    max_speed: float = 0.5
    max_acceleration: float = 5.0
    coefficient_digits: int = 12


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters as combinations of physical parameters.

    Attributes
    ----------
    keys : tuple of str
        Short names ``b01 ..``.
    columns : tuple of str
        Independent regressor column each base parameter multiplies.
    indices : ndarray of int
        Indices of those columns in :data:`~workbench.robot.dynamics.PARAMETER_NAMES`.
    combinations : tuple of dict
        ``{physical name: coefficient}`` per base parameter.
    mapping : ndarray, shape (r, 79)
        ``beta = mapping @ phi`` (for a ``phi`` that obeys the simplification).
    rank : int
    tolerance : float
    diagonal : ndarray
        Normalised |diag(R)| of the pivoted QR (the rank decision).
    basis : ndarray, shape (r, 79), optional
        Row ``k``: the weights of the regressor columns base parameter ``k``
        multiplies (a unit row without simplification).
    ties : ndarray, shape (n, 79), optional
        The simplification's equalities ``ties @ phi = 0`` (none without).
    simplification : str
        What was simplified (:meth:`SimplificationOptions.describe`).
    """

    keys: tuple[str, ...]
    columns: tuple[str, ...]
    indices: np.ndarray
    combinations: tuple[dict, ...]
    mapping: np.ndarray
    rank: int
    tolerance: float
    diagonal: np.ndarray
    basis: np.ndarray | None = None
    ties: np.ndarray | None = None
    simplification: str = "none"

    @property
    def definitions(self) -> tuple[str, ...]:
        """Human-readable combinations."""
        return tuple(format_combination(c) for c in self.combinations)

    def true_values(self, prototype: Prototype) -> np.ndarray:
        """The base parameters of a prototype (linear friction ``Fc, Fv`` asymptote for Stribeck)."""
        return self.mapping @ dyn.parameter_vector(prototype)

    @property
    def weights(self) -> tuple[dict, ...]:
        """Per base parameter, ``{column name: weight}`` of the columns it multiplies (empty: one column each)."""
        if self.basis is None:
            return ()
        names = dyn.PARAMETER_NAMES
        return tuple({names[j]: float(row[j]) for j in np.flatnonzero(row)} for row in self.basis)

    def regressor(self, w_full: np.ndarray) -> np.ndarray:
        """The base regressor from a full regressor ``(..., 79)``: its independent columns, or their weighted sums."""
        if self.basis is None:
            return w_full[..., self.indices]
        return w_full @ self.basis.T


def random_samples(geometry: Geometry, options: BaseOptions = BaseOptions()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random ``(q, dq, ddq)`` inside the workspace, each of shape (n, 3).

    Slider positions are drawn inside the stroke less a margin; draws where
    the forward kinematics fails or the pose is near-singular are rejected.
    """
    rng = np.random.default_rng(options.seed)
    lo, hi = geometry.stroke
    keep: list[np.ndarray] = []
    count = 0
    for _ in range(50):
        q = rng.uniform(lo + options.margin, hi - options.margin, (4 * options.n_samples, 3))
        for chunk in np.array_split(q, 16):
            chunk = chunk[_assembles(geometry, chunk)]
            if not chunk.shape[0]:
                continue
            cfg = kin.forward_kinematics(geometry, chunk)
            ok = kin.singularity_measure(geometry, cfg) < 20.0
            keep.append(chunk[ok])
            count += int(ok.sum())
        if count >= options.n_samples:
            break
    q = np.concatenate(keep)[: options.n_samples]
    if q.shape[0] < options.n_samples:
        raise IdentificationError(f"base parameters: only {q.shape[0]} of {options.n_samples} random poses lie in the workspace")
    dq = rng.uniform(-options.max_speed, options.max_speed, q.shape)
    ddq = rng.uniform(-options.max_acceleration, options.max_acceleration, q.shape)
    return q, dq, ddq


def _assembles(geometry: Geometry, q: np.ndarray) -> np.ndarray:
    """Which rows of ``q`` the forward kinematics assembles, each judged alone.

    One batched pass (:func:`~workbench.robot.kinematics.assembles`); where a
    Newton matrix is exactly singular, by halving the batch.
    """
    try:
        return kin.assembles(geometry, q)
    except np.linalg.LinAlgError:
        return _assembles_halving(geometry, q)


def _assembles_halving(geometry: Geometry, q: np.ndarray) -> np.ndarray:
    """Which rows of ``q`` the forward kinematics assembles (halving a batch that holds a bad pose)."""
    try:
        kin.forward_kinematics(geometry, q)
        return np.ones(q.shape[0], bool)
    except WorkspaceError:
        if q.shape[0] == 1:
            return np.zeros(1, bool)
    half = q.shape[0] // 2
    return np.concatenate([_assembles_halving(geometry, q[:half]), _assembles_halving(geometry, q[half:])])


def preference_order() -> list[int]:
    """Column order in which independent columns are chosen: platform, rods, J, friction, sliders."""
    names = dyn.PARAMETER_NAMES
    bodies = [3, 2, 5, 7]
    order = [names.index(f"{p}{b}") for b in bodies for p in dyn.INERTIAL_NAMES]
    order += list(range(70, 79))
    order += [names.index(f"{p}{b}") for b in (1, 4, 6) for p in dyn.INERTIAL_NAMES]
    return order


def find_base_parameters(
    w_stacked: np.ndarray,
    names: tuple[str, ...] = dyn.PARAMETER_NAMES,
    tolerance: float = 1e-8,
    order: list[int] | None = None,
    digits: int = 12,
) -> BaseParameters:
    """Base parameters of any stacked regressor ``(m, p)``.

    Parameters
    ----------
    w_stacked : ndarray, shape (m, p)
    names : tuple of str
        Names of the ``p`` columns.
    tolerance : float
        Relative rank threshold on the pivoted-QR diagonal.
    order : list of int, optional
        Preference order of the columns (default: as given).
    digits : int
        Significant digits kept in the coefficients.

    Raises
    ------
    IdentificationError
        Fewer rows than columns, or no non-zero column.
    """
    w = np.asarray(w_stacked, dtype=float)
    m, p = w.shape
    if m < p:
        raise IdentificationError(f"base parameters: {m} regressor rows for {p} parameters; stack more samples")
    norms = np.linalg.norm(w, axis=0)
    scale = norms.max()
    if not scale > 0:
        raise IdentificationError("base parameters: the regressor is zero")
    nz = norms > 1e-12 * scale
    wn = np.zeros_like(w)
    wn[:, nz] = w[:, nz] / norms[nz]
    _, r_mat, _ = scipy.linalg.qr(wn, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r_mat))
    diag = diag / diag[0]
    rank = int(np.sum(diag > tolerance))
    # greedy choice in preference order: keep a column that adds a direction
    order = list(range(p)) if order is None else list(order)
    basis = np.zeros((m, 0))
    chosen: list[int] = []
    for j in order:
        if not nz[j]:
            continue
        v = wn[:, j] - basis @ (basis.T @ wn[:, j])
        v = v - basis @ (basis.T @ v)
        nv = np.linalg.norm(v)
        if nv > tolerance:  # dependent columns leave ~1e-15, independent ones > 1e-5
            chosen.append(j)
            basis = np.hstack([basis, (v / nv)[:, None]])
            if len(chosen) == rank:
                break
    if len(chosen) != rank:
        raise IdentificationError(f"base parameters: chose {len(chosen)} columns for a rank of {rank}; lower the tolerance")
    chosen_sorted = sorted(chosen, key=order.index)
    dep = [j for j in range(p) if j not in chosen_sorted]
    k_mat, *_ = np.linalg.lstsq(w[:, chosen_sorted], w[:, dep], rcond=None)
    mapping = np.zeros((rank, p))
    mapping[np.arange(rank), chosen_sorted] = 1.0
    for jj, j in enumerate(dep):
        mapping[:, j] = k_mat[:, jj]
    big = np.abs(mapping) > 1e-9
    mapping = np.where(big, mapping, 0.0)
    mapping = np.array([[float(f"{x:.{digits}g}") for x in row] for row in mapping])
    combos = []
    for k, j in enumerate(chosen_sorted):
        combo = {names[j]: 1.0}
        for jj in np.flatnonzero(mapping[k]):
            if jj != j:
                combo[names[jj]] = float(mapping[k, jj])
        combos.append(combo)
    return BaseParameters(
        keys=tuple(f"b{k + 1:02d}" for k in range(rank)),
        columns=tuple(names[j] for j in chosen_sorted),
        indices=np.array(chosen_sorted, dtype=int),
        combinations=tuple(combos),
        mapping=mapping,
        rank=rank,
        tolerance=tolerance,
        diagonal=diag,
    )


_BASE_CACHE: dict = {}


def base_parameters(geometry: Geometry, options: BaseOptions = BaseOptions(),
                    simplify: SimplificationOptions = SimplificationOptions(symmetric_legs=False, straight_rods=False),
                    ) -> BaseParameters:
    """Base parameters of the 3-PRS regressor (79 columns) for a geometry, optionally simplified first.

    Parameters
    ----------
    simplify : SimplificationOptions
        The ties of Fig. 1's simplification step (none by default here; the
        identification pipeline applies the paper's).

    The result depends only on the arguments; it is computed once per process.
    """
    key = (geometry, options, simplify)
    if key not in _BASE_CACHE:
        _BASE_CACHE[key] = _base_parameters(geometry, options, simplify)
    return _BASE_CACHE[key]


def _base_parameters(geometry: Geometry, options: BaseOptions, simplify: SimplificationOptions) -> BaseParameters:
    q, dq, ddq = random_samples(geometry, options)
    w = dyn.regressor(geometry, q, dq, ddq).reshape(-1, dyn.N_PARAMETERS)
    if not simplify.active:
        return find_base_parameters(w, tolerance=options.tolerance, order=preference_order(),
                                    digits=options.coefficient_digits)
    simp = simplification(simplify)
    rank_of = {j: k for k, j in enumerate(preference_order())}
    order = sorted(range(simp.size), key=lambda g: rank_of[simp.groups[g][0]])
    red = find_base_parameters(w @ simp.expand, names=simp.names, tolerance=options.tolerance, order=order,
                               digits=options.coefficient_digits)
    chosen = [simp.names.index(c) for c in red.columns]
    mapping = red.mapping @ simp.sum_matrix
    names = dyn.PARAMETER_NAMES
    lead = [simp.groups[g][0] for g in chosen]
    combos = tuple({names[j]: float(row[j]) for j in sorted(np.flatnonzero(row), key=lambda j: j != lead[k])}
                   for k, row in enumerate(mapping))
    return BaseParameters(
        keys=red.keys,
        columns=red.columns,
        indices=np.array(lead, dtype=int),
        combinations=combos,
        mapping=mapping,
        rank=red.rank,
        tolerance=red.tolerance,
        diagonal=red.diagonal,
        basis=simp.expand[:, chosen].T.copy(),
        ties=simp.ties,
        simplification=simplify.describe(),
    )
