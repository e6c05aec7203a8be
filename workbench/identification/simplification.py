"""The simplification step of Fig. 1: the robot's symmetry and its link geometries tie physical parameters together.

The paper's procedure (Fig. 1, Section II) goes from the base parameters to
a simplified identification model (eq. 5) "taking into account the link
geometries and the symmetry of the mechanical system", before the weighted
least squares and the reduction. This module writes that step down as an
explicit option, :class:`SimplificationOptions`, and turns it into linear
algebra on the 79 standard parameters of :mod:`workbench.robot.dynamics`.

What it ties, and why:

* ``symmetric_legs``: the three legs are copies of one design (Table III
  gives one slider and one rod for bodies 1, 4, 6 and 2, 5, 7), each
  described in its own leg frame. So every standard parameter of a slider
  is the same for the three sliders, and likewise for the rods: ``m1 = m4
  = m6``, ``mx2 = mx5 = mx7``, and so on. The drives are *not* tied: the
  friction of each joint is its own (Table IV gives different values per
  joint), and ``J`` stays per actuator, as in the paper's 12-parameter
  Model 2 (three rigid-body parameters, three ``J``, six friction).
* ``straight_rods``: a connecting rod is a straight link whose centre of
  mass lies on the line through its revolute and spherical joints (Table
  III gives only ``lx`` for the rods), so its first moment across that line
  in the plane of its rotation is zero: ``my2 = my5 = my7 = 0``.

A tied group becomes one simplified parameter, the *sum* of its members
(``m2 + m5 + m7``, as the paper's Table VIII writes ``sum m_i``); it
multiplies the *mean* of its members' regressor columns, which predicts the
same forces whenever the members are equal. In matrix form ``phi = T psi``
(:attr:`Simplification.expand`), ``psi = S phi`` (:attr:`~Simplification.sum_matrix`)
for a ``phi`` that satisfies the ties, and ``E phi = 0``
(:attr:`~Simplification.ties`) states the ties for the feasibility check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.robot import dynamics as dyn

__all__ = ["SimplificationOptions", "Simplification", "simplification", "SLIDERS", "RODS"]

#: Body numbers of the sliders and of the rods, leg by leg (the paper's numbering).
SLIDERS = (1, 4, 6)
RODS = (2, 5, 7)


@dataclass(frozen=True)
class SimplificationOptions:
    """Which simplifications of Fig. 1 the identification applies: none by default.

    The paper's models are untied: its complete model (Model 1) has the 28
    base parameters and its Table VIII names single bodies (``Izz7``), so
    its base set is not tied across the legs. The ties stay an option
    (``workbench identify --simplify``; the study's one-seed "-simp" runs
    show their effect).

    Attributes
    ----------
    symmetric_legs : bool
        The three sliders share their standard parameters, and so do the three rods.
    straight_rods : bool
        Each rod's centre of mass lies on the line through its joints (``my = 0``).
    """

    symmetric_legs: bool = False
    straight_rods: bool = False

    @classmethod
    def both(cls) -> "SimplificationOptions":
        """Both ties on: symmetric legs and straight rods."""
        return cls(symmetric_legs=True, straight_rods=True)

    @property
    def active(self) -> bool:
        """Whether anything is simplified."""
        return self.symmetric_legs or self.straight_rods

    def describe(self) -> str:
        """One line for a model's provenance and the reports."""
        parts = []
        if self.symmetric_legs:
            parts.append("symmetric legs (sliders 1 = 4 = 6, rods 2 = 5 = 7)")
        if self.straight_rods:
            parts.append("straight rods (my2 = my5 = my7 = 0)")
        return ", ".join(parts) if parts else "none"


@dataclass(frozen=True)
class Simplification:
    """The simplified parameters as groups of standard parameters.

    Attributes
    ----------
    names : tuple of str
        Name of each simplified parameter: its first member (``"m2"`` for
        ``m2 + m5 + m7``).
    groups : tuple of tuple of int
        Indices (into :data:`~workbench.robot.dynamics.PARAMETER_NAMES`) of
        the members of each simplified parameter.
    expand : ndarray, shape (79, p)
        ``T``: ``phi = T psi`` (each member gets ``1 / len(group)`` of its sum).
    sum_matrix : ndarray, shape (p, 79)
        ``S``: ``psi = S phi`` (sum over the members).
    ties : ndarray, shape (n, 79)
        ``E``: ``E phi = 0`` holds exactly when ``phi`` obeys the simplification.
    options : SimplificationOptions
    """

    names: tuple[str, ...]
    groups: tuple[tuple[int, ...], ...]
    expand: np.ndarray
    sum_matrix: np.ndarray
    ties: np.ndarray
    options: SimplificationOptions

    @property
    def size(self) -> int:
        """Number of simplified parameters."""
        return len(self.names)


def simplification(options: SimplificationOptions = SimplificationOptions.both()) -> Simplification:
    """The groups, ``T``, ``S`` and ``E`` of a simplification (identity when nothing is simplified)."""
    names = dyn.PARAMETER_NAMES
    index = {n: i for i, n in enumerate(names)}
    zero: set[int] = set()
    if options.straight_rods:
        zero |= {index[f"my{b}"] for b in RODS}
    grouped: dict[int, tuple[int, ...]] = {}
    if options.symmetric_legs:
        for bodies in (SLIDERS, RODS):
            for p in dyn.INERTIAL_NAMES:
                members = tuple(index[f"{p}{b}"] for b in bodies)
                if members[0] not in zero:
                    grouped[members[0]] = members
    done: set[int] = set()
    groups: list[tuple[int, ...]] = []
    for i in range(len(names)):
        if i in zero or i in done:
            continue
        members = grouped.get(i, (i,))
        groups.append(members)
        done.update(members)
    p = len(groups)
    expand = np.zeros((len(names), p))
    summ = np.zeros((p, len(names)))
    ties = []
    for g, members in enumerate(groups):
        expand[list(members), g] = 1.0 / len(members)
        summ[g, list(members)] = 1.0
        for other in members[1:]:
            row = np.zeros(len(names))
            row[members[0]], row[other] = 1.0, -1.0
            ties.append(row)
    for i in sorted(zero):
        row = np.zeros(len(names))
        row[i] = 1.0
        ties.append(row)
    return Simplification(
        names=tuple(names[g[0]] for g in groups),
        groups=tuple(groups),
        expand=expand,
        sum_matrix=summ,
        ties=np.array(ties).reshape(-1, len(names)),
        options=options,
    )
