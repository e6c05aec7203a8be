"""Dynamic models as parameter sets on the regressor: true, complete (Model 1), reduced (Model 2), consistent (Model 3).

A :class:`DynamicModel` is a list of parameters, each multiplying one column of
the regressor of :mod:`workbench.robot.dynamics` and each defined as a linear
combination of the physical parameters (a base parameter, as Table VIII writes
them). The actuator forces it predicts are

    tau = sum_j W[:, column_j] * value_j.

The true model of a prototype uses every physical parameter with its file's
value; identification writes the complete, reduced and consistent models to
``models/identified/<prototype>/{complete,reduced,consistent}.toml``.

Model file format (TOML, SI units)::

    name = "prototype1-reduced"
    kind = "reduced"                 # "complete", "reduced", "consistent" or "true"
    prototype = "prototype1"
    smoothing_velocity = 0.001       # regularisation of sign() in Fc columns, m/s
    covariance = [[3.84, 0.12], [0.12, 0.25]]   # optional: the estimate's covariance, rows in parameter order
    allow_nonphysical = false        # optional: true runs a model whose M(q), J included, is indefinite

    [provenance]                     # free-form: trajectories, noise, seed, versions

    [parameters.b11]                 # one table per parameter, keyed by a short name
    column = "my3"                   # the regressor column it multiplies
    definition = "my3 - 0.45*(m1 + m2)"   # human-readable linear combination
    combination = { my3 = 1.0, m1 = -0.45, m2 = -0.45 }
    value = -16.32
    std = 1.96                       # standard deviation of the estimate (optional)

A parameter of a simplified model (tied legs, see
:mod:`workbench.identification.simplification`) multiplies a weighted sum of
regressor columns; its table then also has
``weights = { m2 = 0.333333333333, m5 = 0.333333333333, m7 = 0.333333333333 }``
(``column`` names the first of them).

``covariance`` (optional) is the covariance of the identified values, as the
identification's weighted least squares reports it: an n x n array of rows
in the order of the ``[parameters]`` tables, symmetric (to
:data:`COVARIANCE_TOLERANCE` relative to its largest entry), finite and
positive semidefinite (its least eigenvalue at least ``-COVARIANCE_TOLERANCE``
times its largest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from workbench.errors import ModelFileError
from workbench.inputs import a_value
from workbench.robot import dynamics as dyn
from workbench.robot.kinematics import Configuration
from workbench.robot.prototype import Geometry, Prototype

__all__ = ["MODEL_KINDS", "COVARIANCE_TOLERANCE", "DynamicModel", "true_model", "load_model", "save_model",
           "check_covariance", "format_combination"]

MODEL_KINDS = ("true", "complete", "reduced", "consistent")

_MODEL_KEYS = ("name", "kind", "prototype", "smoothing_velocity", "covariance", "provenance", "parameters",
               "allow_nonphysical")

#: Relative tolerance of a model file's covariance: asymmetry relative to its largest entry, and a negative
#: eigenvalue relative to its largest one (a covariance written with 17 digits round-trips exactly; a
#: matrix printed with fewer digits or computed in another order is symmetric and PSD to about 1e-12).
COVARIANCE_TOLERANCE = 1e-9
_PARAMETER_KEYS = ("column", "definition", "combination", "value", "std", "weights")


def _is_mass(name: str) -> bool:
    return name[0] == "m" and name[1:].isdigit()


def _is_nonnegative(name: str) -> bool:
    return name[:1] == "J" and name[1:].isdigit() or name[:2] in ("Fc", "Fv") and name[2:].isdigit()


def format_combination(combination: Mapping[str, float], digits: int = 6) -> str:
    """Human-readable form of a linear combination of physical parameters."""
    parts = []
    for name, coef in combination.items():
        if coef == 0:
            continue
        mag = abs(coef)
        term = name if math.isclose(mag, 1.0, rel_tol=1e-12) else f"{mag:.{digits}g}*{name}"
        parts.append(("-" if coef < 0 else "+") + " " + term)
    text = " ".join(parts) or "0"
    return text[2:] if text.startswith("+ ") else "-" + text[2:] if text.startswith("- ") else text


@dataclass(frozen=True)
class DynamicModel:
    """A dynamic model linear in its parameters.

    Attributes
    ----------
    name, kind : str
        ``kind`` is ``"true"``, ``"complete"`` (Model 1), ``"reduced"`` (Model 2)
        or ``"consistent"`` (Model 3, Model 1 moved to the nearest physically consistent point).
    keys : tuple of str
        Short names of the parameters.
    columns : tuple of str
        Regressor column (a name of :data:`~workbench.robot.dynamics.PARAMETER_NAMES`)
        each parameter multiplies.
    values : ndarray
    std : ndarray or None
        Standard deviations of identified values.
    combinations : tuple of dict
        Each parameter as a linear combination of physical parameters.
    smoothing_velocity : float
        Regularisation of ``sign(dq)`` in the Coulomb columns (m/s).
    prototype : str
    provenance : dict
    weights : tuple of dict
        Per parameter, ``{column name: weight}`` of the regressor columns it
        multiplies; empty (the default): each parameter multiplies its
        ``column`` with weight 1.
    covariance : ndarray or None
        Shape (size, size), in the order of ``keys``: the covariance of the
        identified values (weighted least squares), None when not known.
    allow_nonphysical : bool
        The file's ``allow_nonphysical = true``: run the model even where its
        ``M(q)`` (J included) is not positive definite
        (:mod:`workbench.robot.physical`); the run's summary says so.
    """

    name: str
    kind: str
    keys: tuple[str, ...]
    columns: tuple[str, ...]
    values: np.ndarray
    std: np.ndarray | None
    combinations: tuple[dict, ...]
    smoothing_velocity: float = 1e-3
    prototype: str = ""
    provenance: dict = field(default_factory=dict, compare=False)
    weights: tuple[dict, ...] = ()
    covariance: np.ndarray | None = field(default=None, compare=False)
    allow_nonphysical: bool = False

    @property
    def column_indices(self) -> np.ndarray:
        """Indices of the (first) columns in the full regressor."""
        return np.array([dyn.PARAMETER_NAMES.index(c) for c in self.columns], dtype=int)

    @property
    def basis(self) -> np.ndarray:
        """Shape (size, 79): row ``j`` holds the weights of the regressor columns parameter ``j`` multiplies."""
        out = np.zeros((self.size, dyn.N_PARAMETERS))
        if not self.weights:
            out[np.arange(self.size), self.column_indices] = 1.0
            return out
        for j, wts in enumerate(self.weights):
            for name, w in wts.items():
                out[j, dyn.PARAMETER_NAMES.index(name)] = w
        return out

    def expanded(self) -> "DynamicModel":
        """The same model with one parameter per regressor column (itself when it has no weights).

        Each parameter of the result is one non-zero entry of
        :meth:`equivalent_vector`; code generators and FMU exports that take
        one column per parameter use this form.
        """
        if not self.weights:
            return self
        phi = self.equivalent_vector()
        idx = np.flatnonzero(phi)
        names = tuple(dyn.PARAMETER_NAMES[i] for i in idx)
        basis = self.basis
        combos = []
        for i in idx:
            comb: dict = {}
            for j in np.flatnonzero(basis[:, i]):
                for k, c in self.combinations[j].items():
                    comb[k] = comb.get(k, 0.0) + basis[j, i] * c
            combos.append(comb)
        return replace(self, keys=names, columns=names, values=phi[idx], std=None, combinations=tuple(combos),
                       weights=(), covariance=None)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.values)

    def equivalent_vector(self) -> np.ndarray:
        """A full 79-vector that predicts the same forces (values at their columns)."""
        if self.weights:
            return self.basis.T @ np.asarray(self.values, dtype=float)
        phi = np.zeros(dyn.N_PARAMETERS)
        np.add.at(phi, self.column_indices, self.values)
        return phi

    def regressor(self, geometry: Geometry, q, dq, ddq, config: Configuration | None = None) -> np.ndarray:
        """The model's own regressor, shape (N, 3, size)."""
        w = dyn.regressor(geometry, q, dq, ddq, config, smoothing_velocity=self.smoothing_velocity)
        return w @ self.basis.T if self.weights else w[..., self.column_indices]

    def forces(self, geometry: Geometry, q, dq, ddq, config: Configuration | None = None) -> np.ndarray:
        """Predicted actuator forces, shape (N, 3)."""
        return self.regressor(geometry, q, dq, ddq, config) @ self.values

    def mass_matrix(self, geometry: Geometry, q, config: Configuration | None = None) -> np.ndarray:
        """``M(q)`` of the model, shape (N, 3, 3)."""
        return dyn.mass_matrix(geometry, self.equivalent_vector(), q, config)

    def coriolis_vector(self, geometry: Geometry, q, dq, config: Configuration | None = None) -> np.ndarray:
        """``C(q, dq)`` of the model, shape (N, 3)."""
        return dyn.coriolis_vector(geometry, self.equivalent_vector(), q, dq, config)

    def gravity_vector(self, geometry: Geometry, q, config: Configuration | None = None) -> np.ndarray:
        """``G(q)`` of the model, shape (N, 3)."""
        return dyn.gravity_vector(geometry, self.equivalent_vector(), q, config)

    def friction_force(self, dq) -> np.ndarray:
        """The model's linear friction ``Fc sign(dq) + Fv dq``, shape (N, 3)."""
        return dyn.friction_force(self.equivalent_vector(), dq, self.smoothing_velocity)

    def true_values(self, prototype: Prototype) -> np.ndarray:
        """Each parameter's value computed from a prototype's physical parameters."""
        phi = dict(zip(dyn.PARAMETER_NAMES, dyn.parameter_vector(prototype)))
        return np.array([sum(c * phi[k] for k, c in comb.items()) for comb in self.combinations])


def true_model(prototype: Prototype, friction: bool = True) -> DynamicModel:
    """The prototype's own parameters as a model over all 79 regressor columns.

    For a Stribeck prototype the linear friction columns carry ``Fc`` and ``Fv``
    (the high-speed asymptote of eq. 14); ``friction=False`` leaves them out.
    """
    names = dyn.PARAMETER_NAMES if friction else dyn.PARAMETER_NAMES[:73]
    values = dyn.parameter_vector(prototype, friction=friction)[: len(names)]
    keep = [i for i, v in enumerate(values) if v != 0.0]
    return DynamicModel(
        name=f"{prototype.name}-true",
        kind="true",
        keys=tuple(names[i] for i in keep),
        columns=tuple(names[i] for i in keep),
        values=values[keep],
        std=None,
        combinations=tuple({names[i]: 1.0} for i in keep),
        smoothing_velocity=prototype.friction.smoothing_velocity,
        prototype=prototype.name,
    )


def load_model(path: str | Path) -> DynamicModel:
    """Load and validate a model file.

    Raises
    ------
    ModelFileError
        When the file is missing or a key is invalid.
    """
    from workbench.inputs import read_toml

    path = Path(path)
    data = read_toml(path, "model file", ModelFileError)
    for k in data:
        if k not in _MODEL_KEYS:
            raise ModelFileError(path, k, f"a known key ({', '.join(_MODEL_KEYS)}); is it misspelt?")
    kind = data.get("kind")
    if kind not in MODEL_KINDS:
        raise ModelFileError(path, "kind", f"expected one of {', '.join(MODEL_KINDS)}, got {kind!r}")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ModelFileError(path, "parameters", "expected a [parameters] table with at least one parameter")
    prov = data.get("provenance", {})
    if not isinstance(prov, dict):
        raise ModelFileError(path, "provenance", f"expected a table, got {a_value(prov)}")
    keys, columns, values, stds, combos, weights = [], [], [], [], [], []
    for key, entry in params.items():
        where = f"parameters.{key}"
        if not isinstance(entry, dict):
            raise ModelFileError(path, where, "expected a table with column, combination and value")
        for k in entry:
            if k not in _PARAMETER_KEYS:
                raise ModelFileError(path, f"{where}.{k}", f"a known key ({', '.join(_PARAMETER_KEYS)}); is it misspelt?")
        col = entry.get("column")
        if col not in dyn.PARAMETER_NAMES:
            raise ModelFileError(path, f"{where}.column", f"expected a regressor column name such as 'my3', got {col!r}")
        val = entry.get("value")
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ModelFileError(path, f"{where}.value", f"expected a finite number, got {val!r}")
        comb = entry.get("combination", {col: 1.0})
        if not isinstance(comb, dict) or not comb or not all(
                k in dyn.PARAMETER_NAMES and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for k, v in comb.items()):
            raise ModelFileError(path, f"{where}.combination", "expected a table of physical parameter names to "
                                                               "finite coefficients")
        if len(comb) == 1:  # the parameter is one physical parameter (times a positive factor): its sign is known
            (phys, coef), = comb.items()
            if coef > 0 and _is_mass(phys) and not val > 0:
                raise ModelFileError(path, f"{where}.value", f"a positive mass ({phys}), got {val!r}")
            if coef > 0 and _is_nonnegative(phys) and val < 0:
                raise ModelFileError(path, f"{where}.value", f"a non-negative {phys} (inertia or friction "
                                                             f"coefficient), got {val!r}")
        std = entry.get("std", math.nan)
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not (math.isnan(std) or 0 <= std < math.inf):
            raise ModelFileError(path, f"{where}.std", f"a standard deviation >= 0, got {std!r}")
        wts = entry.get("weights")
        if wts is not None:
            if (not isinstance(wts, dict) or not wts or col not in wts
                    or not all(k in dyn.PARAMETER_NAMES and isinstance(v, (int, float)) and not isinstance(v, bool)
                               and math.isfinite(v) for k, v in wts.items())):
                raise ModelFileError(path, f"{where}.weights", "expected a table of regressor column names "
                                                                f"(including column {col!r}) to finite weights")
            weights.append({k: float(v) for k, v in wts.items()})
        else:
            weights.append({col: 1.0})
        keys.append(key)
        columns.append(col)
        values.append(float(val))
        stds.append(float(std))
        combos.append({k: float(v) for k, v in comb.items()})
    sv = data.get("smoothing_velocity", 1e-3)
    if isinstance(sv, bool) or not isinstance(sv, (int, float)) or not sv > 0:
        raise ModelFileError(path, "smoothing_velocity", f"expected a positive number, got {sv!r}")
    allow = data.get("allow_nonphysical", False)
    if not isinstance(allow, bool):
        raise ModelFileError(path, "allow_nonphysical", f"expected true or false, got {a_value(allow)}")
    stds_arr = np.array(stds)
    covariance = _read_covariance(path, data.get("covariance"), len(keys)) if "covariance" in data else None
    return DynamicModel(
        name=str(data.get("name", path.stem)),
        kind=kind,
        keys=tuple(keys),
        columns=tuple(columns),
        values=np.array(values),
        std=None if np.all(np.isnan(stds_arr)) else stds_arr,
        combinations=tuple(combos),
        smoothing_velocity=float(sv),
        prototype=str(data.get("prototype", "")),
        provenance=dict(prov),
        weights=tuple(weights) if any(w != {c: 1.0} for w, c in zip(weights, columns)) else (),
        covariance=covariance,
        allow_nonphysical=allow,
    )


def _read_covariance(path: Path, rows, n: int) -> np.ndarray:
    """The ``covariance`` key of a model file, checked: n x n, finite, symmetric and PSD to the tolerance."""
    if (not isinstance(rows, list) or len(rows) != n or not all(isinstance(r, list) and len(r) == n for r in rows)
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for r in rows for v in r)):
        raise ModelFileError(path, "covariance", f"an array of {n} rows of {n} numbers (one per parameter), "
                                                 f"got {a_value(rows)}")
    return check_covariance(np.array(rows, dtype=float), lambda what: ModelFileError(path, "covariance", what))


def check_covariance(cov: np.ndarray, fail=None) -> np.ndarray:
    """``cov`` if it is a valid covariance (finite, square, symmetric, PSD to :data:`COVARIANCE_TOLERANCE`).

    ``fail(expected)`` makes the exception raised (default: ``ValueError``).
    """
    fail = fail or ValueError
    cov = np.asarray(cov, dtype=float)
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1]:
        raise fail(f"a square matrix, got shape {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise fail("finite numbers, got NaN or infinity")
    scale = float(np.max(np.abs(cov))) if cov.size else 0.0
    asym = float(np.max(np.abs(cov - cov.T))) if cov.size else 0.0
    if asym > COVARIANCE_TOLERANCE * scale:
        raise fail(f"a symmetric matrix (to {COVARIANCE_TOLERANCE:g} of its largest entry), asymmetric by {asym:.3g}")
    if cov.size:
        eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
        if eig[0] < -COVARIANCE_TOLERANCE * max(float(eig[-1]), 0.0):
            raise fail(f"a positive semidefinite matrix, its least eigenvalue is {eig[0]:.3g} "
                       f"(largest {eig[-1]:.3g})")
    return cov


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def save_model(model: DynamicModel, path: str | Path, header: str = "") -> Path:
    """Write a model file that :func:`load_model` reads back exactly."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [
        f"name = {_toml_value(model.name)}",
        f"kind = {_toml_value(model.kind)}",
        f"prototype = {_toml_value(model.prototype)}",
        f"smoothing_velocity = {_toml_value(model.smoothing_velocity)}",
        *(["allow_nonphysical = true  # M(q), J included, is not positive definite everywhere: run anyway"]
          if model.allow_nonphysical else []),
    ]
    if model.covariance is not None:
        cov = np.asarray(model.covariance, dtype=float)
        if cov.shape != (model.size, model.size):
            raise ValueError(f"model {model.name}: covariance of shape {cov.shape}, expected {(model.size,) * 2}")
        cov = 0.5 * (cov + cov.T)  # written exactly symmetric
        lines.append("covariance = [")
        lines += [f"  {_toml_value([float(v) for v in row])}," for row in cov]
        lines.append("]")
    lines += [
        "",
        "[provenance]",
    ]
    lines += [f"{k} = {_toml_value(v)}" for k, v in model.provenance.items()]
    for j, key in enumerate(model.keys):
        lines += [
            "",
            f"[parameters.{key}]",
            f"column = {_toml_value(model.columns[j])}",
            f"definition = {_toml_value(format_combination(model.combinations[j]))}",
            f"combination = {_toml_value(model.combinations[j])}",
            f"value = {_toml_value(model.values[j])}",
        ]
        if model.weights:
            lines.append(f"weights = {_toml_value(model.weights[j])}")
        if model.std is not None and math.isfinite(model.std[j]):
            lines.append(f"std = {_toml_value(model.std[j])}")
    path.write_text("\n".join(lines) + "\n")
    return path
