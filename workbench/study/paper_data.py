"""The paper's published numbers (Tables II, V-IX, the path errors of Section V), to print beside the workbench's own.

Values are copied from the paper (Díaz-Rodríguez et al., 2013) as printed;
Tables V and VI are identical in the paper (a reading of the paper we take: do not tune to them).
RMS errors are in mm.
"""

from __future__ import annotations

__all__ = ["TABLE_II", "TABLE_II_SIZES", "table_ii_total", "RMS_TABLES", "TABLE_VIII", "TABLE_IX", "PATH_ERRORS_MM"]

#: Table II: (additions/subtractions, multiplications/divisions) per term and model.
TABLE_II = {
    "complete": {"M": (639, 838), "C": (1247, 2989), "G": (91, 197), "M+C+G": (1974, 4024)},
    "reduced": {"M": (46, 140), "C": (59, 222), "G": (31, 76), "M+C+G": (136, 438)},
}
#: The sizes of the models Table II counts: Model 1 the 28 base parameters, Model 2 the 12 relevant ones.
TABLE_II_SIZES = {"complete": 28, "reduced": 12}


def table_ii_total(model: str, term: str = "M+C+G") -> int:
    """A Table II row's ``+/-`` and ``x/÷`` together: M+C+G is 5998 operations for Model 1, 574 for Model 2."""
    additions, multiplications = TABLE_II[model][term]
    return additions + multiplications

#: Table IX: RMS error of eq. (16) on the actual robot, mm, per model and test trajectory 1-4.
TABLE_IX = {"complete": (0.8679, 1.4869, 1.2938, 1.5737), "reduced": (0.5026, 0.6211, 0.4935, 0.5379)}

#: Section V: the path errors on the actual robot, "within" these bounds (mm), per model.
PATH_ERRORS_MM = {"complete": 3.5, "reduced": 2.0}

#: Tables V (Prototype 1), VI (Prototype 2), VII (Prototype 3): RMS error of eq. (16), mm,
#: per model and test trajectory 1-4; "rig": Table IX, the actual robot, whose stand-in the rig is.
RMS_TABLES = {
    "1": {"complete": (0.05596, 0.09392, 0.08558, 0.12354), "reduced": (0.04988, 0.07933, 0.07021, 0.10225)},
    "2": {"complete": (0.05596, 0.09392, 0.08558, 0.12354), "reduced": (0.04988, 0.07933, 0.07021, 0.10225)},
    "3": {"complete": (0.06592, 0.13500, 0.09563, 0.18938), "reduced": (0.06275, 0.10296, 0.09075, 0.13883)},
    "rig": TABLE_IX,
}

#: Table VIII: the relevant parameters identified on the actual robot (value, std), SI units.
TABLE_VIII = (
    ("my3 - sin(2 pi/3) lm sum_{i=1..5} m_i", -16.32, 1.96),
    ("sum_{i=1..7} m_i", 53.96, 1.55),
    ("Izz7 + lr^2 sum_{i=1..5} m_i", 45.99, 11.58),
)
