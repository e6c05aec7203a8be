"""The report's Table II: what each identified model costs to evaluate, in two forms, beside the paper's counts.

Per prototype (its first identification seed) and model (Model 1, Model 2
and Model 3 when the identification wrote one), :func:`table_ii_section`
counts with :mod:`workbench.study.opcount`

* (a) the generated ``M``, ``C`` and ``G`` as three programs, the model's
  values folded in (the paper's Table II counts these terms), and
* (b) the regressor form ``tau = Y(q, dq, ddq) phi``: one program, only the
  model's columns computed, the shared kinematics once,

and writes ``table_ii.csv``. The paper's totals (5998 and 574 operations)
come from :data:`workbench.study.paper_data.TABLE_II`; the sizes in the
captions and sentences come from the model files.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

from workbench.study.page import MODEL_LABELS, table, write_table_csv

__all__ = ["KINDS", "ModelCost", "model_costs", "table_ii_section"]

#: The model files an identification may write, in the order the table shows them.
KINDS = ("complete", "reduced", "consistent")
_LABELS = {"complete": "Model 1", "reduced": "Model 2", "consistent": "Model 3"}


@dataclass(frozen=True)
class ModelCost:
    """Table II's numbers for one model file.

    Attributes
    ----------
    prototype : str
    seed : int
    kind : str
        ``complete``, ``reduced`` or ``consistent``.
    size : int
        The model's parameters (friction included), as its file has them.
    rigid : int
        Of those, the parameters on rigid-body columns (bodies 1-7).
    drive : int
        On ``J`` columns.
    friction : int
        On friction columns only (counted in neither form).
    terms : ModelCount
        Form (a).
    regressor : RegressorCount
        Form (b).
    drive_operations : int
        Form (b) of the model's ``J`` parameters alone: the rest of form (b) is its rigid-body parameters
        and the kinematics they need.
    """

    prototype: str
    seed: int
    kind: str
    size: int
    rigid: int
    drive: int
    friction: int
    terms: object
    regressor: object
    drive_operations: int = 0

    @property
    def generated_operations(self) -> int:
        """Form (a): ``+/-`` and ``x/÷`` of M + C + G."""
        t = self.terms.terms["M+C+G"]
        return t.additions + t.multiplications


def _split(model) -> tuple[int, int, int]:
    """Parameters on rigid-body columns, on J columns only, on friction columns only."""
    import numpy as np

    rigid = drive = friction = 0
    for row in np.asarray(model.basis):
        cols = np.flatnonzero(row)
        if np.any(cols < 70):
            rigid += 1
        elif np.any(cols < 73):
            drive += 1
        else:
            friction += 1
    return rigid, drive, friction


def _drive_operations(geometry, model) -> int:
    """Form (b) of a model's parameters on ``J`` columns only."""
    from workbench.robot.codegen import regressor_form_program
    from workbench.study.opcount import rigid_basis

    c = regressor_form_program(geometry, [b for b in rigid_basis(model) if min(b) >= 70]).count()
    return c.additions + c.multiplications


def model_costs(model_file: Path, prototype: str, seed: int, kind: str, geometry) -> ModelCost:
    """Both forms' counts for one model file."""
    from workbench.robot.dynamic_model import load_model
    from workbench.study.opcount import count_model, count_regressor_form

    m = load_model(model_file)
    e = m.expanded()
    terms = count_model(kind, geometry, e.column_indices, e.values, timed=False)
    reg = count_regressor_form(kind, geometry, m)
    return ModelCost(prototype, seed, kind, m.size, *_split(m), terms, reg, _drive_operations(geometry, m))


def _geometry(prototype: str):
    from workbench.robot.prototype import load_prototype

    if prototype == "rig":
        from workbench.robot.rig import load_rig

        return load_rig("rig").plant_prototype().geometry
    return load_prototype(prototype).geometry


def _pair(*counts: int) -> str:
    """``a / m`` kept on one line (non-breaking spaces): a table cell that wraps it reads as three numbers."""
    return "\u00a0/\u00a0".join(str(c) for c in counts)


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.1f}" if b else "-"


def table_ii_section(idents, models_root: Path, protos, out: Path | None = None) -> str:
    """The Table II section's HTML (and ``out/table_ii.csv``): both forms per prototype and model.

    Parameters
    ----------
    idents : sequence of IdentificationSummary
    models_root : Path
        The folder of the identified models.
    protos : sequence of str
        The prototypes of the report, in order.
    out : Path, optional
        Where ``table_ii.csv`` goes.
    """
    from workbench.study.identified import IdentificationJob, model_folder
    from workbench.study.paper_data import TABLE_II, TABLE_II_SIZES, table_ii_total
    from workbench.study.opcount import TERMS

    costs: list[ModelCost] = []
    per_seed: dict[str, list[ModelCost]] = {}
    for p in protos:
        seeds = sorted({s.seed for s in idents if s.prototype == p and s.level == "1" and not s.simplify
                        and s.effects == "all"})
        if not seeds:
            continue
        geometry = _geometry(p)
        for seed in seeds:
            folder = model_folder(models_root, IdentificationJob(p, seed, "1"))
            for kind in KINDS if seed == seeds[0] else ("reduced",):
                f = folder / f"{kind}.toml"
                if not f.is_file():
                    continue
                if seed == seeds[0]:
                    costs.append(model_costs(f, p, seed, kind, geometry))
                    if kind == "reduced":
                        per_seed.setdefault(p, []).append(costs[-1])
                else:  # the other seeds' Model 2: its size and form (b), for the count against the size
                    from workbench.robot.dynamic_model import load_model
                    from workbench.study.opcount import count_regressor_form

                    m = load_model(f)
                    per_seed.setdefault(p, []).append(
                        ModelCost(p, seed, kind, m.size, *_split(m), None, count_regressor_form(kind, geometry, m)))
    if not costs:
        return ""
    header = ["prototype (seed)", "model", "size", "rigid / J / friction", *[f"{t} (a)" for t in TERMS],
              "total (a)", "Y phi (b)", "total (b)"]
    rows, csv_rows = [], []
    for c in costs:
        label = MODEL_LABELS.get(c.kind, _LABELS.get(c.kind, c.kind))
        terms = [c.terms.terms[t] for t in TERMS]
        r = c.regressor
        rows.append([f"{c.prototype} ({c.seed})", label, str(c.size), _pair(c.rigid, c.drive, c.friction),
                     *[_pair(t.additions, t.multiplications) for t in terms], str(c.generated_operations),
                     _pair(r.additions, r.multiplications), str(r.operations)])
        csv_rows.append([c.prototype, str(c.seed), c.kind, str(c.size), str(c.rigid), str(c.drive), str(c.friction),
                         *[str(x) for t in terms for x in (t.additions, t.multiplications)],
                         str(r.additions), str(r.multiplications), str(r.functions)])
    for kind in ("complete", "reduced"):
        rows.append(["paper (actual robot)", _LABELS[kind], str(TABLE_II_SIZES[kind]), "",
                     *[_pair(*TABLE_II[kind][t]) for t in TERMS], str(table_ii_total(kind)), "-", "-"])
    if out is not None:
        write_table_csv(Path(out) / "table_ii.csv",
                  ["prototype", "seed", "model", "n_parameters", "rigid_body", "drive", "friction",
                   *[f"{t}_{k}" for t in TERMS for k in ("additions", "multiplications")],
                   "regressor_additions", "regressor_multiplications", "regressor_functions"], csv_rows)
    return ("<h2>Cost of the model (Table II analogue)</h2><p class='note'>Additions / multiplications "
            "(+/- / x/÷) to evaluate each identified model, first identification seed per prototype. (a) The "
            "generated straight-line code of M, C and G, three programs with the model's values folded in "
            "(the paper's Table II counts these terms); M + C + G is their sum, so the kinematics they share is "
            "counted in each. (b) The regressor form tau = Y(q, dq, ddq) phi: one program with the identified "
            "values as inputs, only the model's columns computed and the kinematics they share computed once. "
            "Friction columns are in neither form (they are not M, C or G); the rod angles from forward "
            "kinematics are inputs to both. Size: the model file's parameters, split by the columns they multiply "
            "(rigid-body, J, friction); total: +/- and x/÷ together.</p>" + table(header, rows, left=2)
            + _sentences(costs, per_seed))


def _sentences(costs: list[ModelCost], per_seed: dict[str, list[ModelCost]]) -> str:
    """What the counts say against the paper's, from the counts themselves."""
    from workbench.study.paper_data import TABLE_II_SIZES, table_ii_total

    p1, p2 = table_ii_total("complete"), table_ii_total("reduced")
    parts = [f"The paper: Model 1 ({TABLE_II_SIZES['complete']} parameters) costs {p1} operations for M + C + G, "
             f"Model 2 ({TABLE_II_SIZES['reduced']} parameters, three of them rigid-body, Table VIII) {p2}: "
             f"Model 1 / Model 2 = {_ratio(p1, p2)}."]
    by = {(c.prototype, c.kind): c for c in costs}
    for p in dict.fromkeys(c.prototype for c in costs):
        mine = [by[(p, k)] for k in KINDS if (p, k) in by]
        text = f"Prototype {html.escape(p)}: " + "; ".join(
            f"{_LABELS.get(c.kind, c.kind)} ({c.size} parameters, {c.rigid} rigid-body) {c.generated_operations} "
            f"operations in form (a), {c.regressor.operations} in form (b)" for c in mine) + "."
        a, b = by.get((p, "complete")), by.get((p, "reduced"))
        if b is not None:
            text += (f" Of Model 2's {b.regressor.operations} operations in form (b), its {b.drive} J parameters "
                     f"take {b.drive_operations}; its {b.rigid} rigid-body parameters, with the kinematics they "
                     "need, the rest.")
        if a is not None and b is not None:
            text += (f" Model 1 / Model 2: {_ratio(a.generated_operations, b.generated_operations)} in form (a), "
                     f"{_ratio(a.regressor.operations, b.regressor.operations)} in form (b) (the paper: "
                     f"{_ratio(p1, p2)}).")
        seeds = sorted(per_seed.get(p, []), key=lambda c: c.seed)
        if len(seeds) > 1:
            text += (" Model 2 over the seeds, size: operations (b): "
                     + ", ".join(f"{c.size}: {c.regressor.operations}" for c in
                                 sorted(seeds, key=lambda c: (c.size, c.seed))) + ".")
        parts.append(text)
    parts.append(
        "What differs: the paper's Model 2 keeps three rigid-body parameters; the cost follows the rigid-body "
        "parameters kept more than the size, because a parameter of a rod or of the platform needs that body's "
        "angular velocity and acceleration, while a slider's mass, J and friction need only the joint's own "
        "acceleration or velocity. The counts also depend on how the expressions are written: ours are traced "
        "from one parametrisation (rod angles as dependent coordinates, 3x3 cofactor solves, common "
        "subexpressions shared within a program), the paper's from its own symbolic model, so the ratio between "
        "models compares with the paper's, the digits do not.")
    return "".join(f"<p>{x}</p>" for x in parts)
