"""The paper's published numbers (Tables II, V-IX, the path errors of Section V), to print beside the workbench's own.

Values are copied from the paper (Díaz-Rodríguez et al., 2013) as printed;
Tables V and VI are identical in the paper (a reading of the paper we take: do not tune to them).
RMS errors are in mm.
"""

from __future__ import annotations

__all__ = ["TABLE_II", "TABLE_II_SIZES", "table_ii_total", "RMS_TABLES", "TABLE_VIII", "TABLE_IX", "PATH_ERRORS_MM",
           "table_difference", "PAPER_CLAIMS"]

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

def table_difference(prototype: str) -> tuple[float, tuple[float, ...]]:
    """Model 2 against Model 1 in one of the paper's RMS tables: the mean over trajectories and each, ``100 (r2 - r1) / r1`` (%)."""
    t = RMS_TABLES[prototype]
    per = tuple(100.0 * (b - a) / a for a, b in zip(t["complete"], t["reduced"]))
    return sum(per) / len(per), per


def _claims() -> dict:
    out = {}
    for p, source in (("1", "Table V"), ("3", "Table VII"), ("rig", "Table IX (the actual robot)")):
        mean, per = table_difference(p)
        out[p] = (round(mean, 1), f"{source}: Model 2 lower by {-max(per):.0f}-{-min(per):.0f} % per trajectory "
                                  f"(mean {mean:.1f} %)")
    # Table VI repeats Table V in print, so Prototype 2's own number is the text's
    out["2"] = (-10.0, "Section IV-C: Model 2 lower by 10 % (the published Table VI repeats Table V)")
    out["1"] = (out["1"][0], out["1"][1] + "; the text calls the two similar")
    out["3"] = (out["3"][0], out["3"][1] + "; the text of Section IV-C says 18 %")
    return {k: out[k] for k in ("1", "2", "3", "rig")}


#: The paper's claim per prototype, computed from its tables here (the one place): Model 2's RMS
#: relative to Model 1's in percent (negative: lower), and where the paper says it.
PAPER_CLAIMS = _claims()

#: Table VIII: the relevant parameters identified on the actual robot (value, std %: the paper's
#: "percentage deviation"), SI units.
TABLE_VIII = (
    ("my3 - sin(2 pi/3) lm sum_{i=1..5} m_i", -16.32, 1.96),
    ("sum_{i=1..7} m_i", 53.96, 1.55),
    ("Izz7 + lr^2 sum_{i=1..5} m_i", 45.99, 11.58),
)
