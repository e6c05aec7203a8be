"""The paper's study end to end: identify per seed, run the matrix, write the report that answers first.

:func:`run_study` reads a study matrix (``scenarios/paper/matrix.toml`` by
default, or the noise sweep ``scenarios/paper/noise_sweep.toml``), finds
which identifications its Model 1 / Model 2 runs need (one per prototype,
identification seed and noise level; the axis ``ident_noise``, when the
matrix has one, is the measurement chain's level, otherwise 1), runs them
(:mod:`.identified`), runs the batch with ``{identified}`` pointing at their
models, runs the robustness section (:mod:`.robustness`: Models 1-3 of the
first seed per prototype drawn from their covariances, ``robustness/``), and
writes ``summary.csv`` (with ``ident_seed`` and ``n_parameters``) and
``index.html`` (:mod:`.report`).

The rig's study (``scenarios/rig/matrix.toml``, :func:`rig_matrix`) has the
prototype axis value ``rig`` and an ablation axis, :data:`ABLATION_AXIS`:
its value :data:`ABLATION_BASE` is the whole rig, the others switch effects
off; the verdict, the tables and the figures use the whole rig only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

__all__ = ["StudyOptions", "StudyResult", "default_matrix", "noise_sweep_matrix", "rig_matrix", "study_jobs",
           "run_study", "model_kind", "missing_model2", "NOISE_AXIS", "IDENTIFIED_MODELS", "REIDENTIFIED_MODELS", "ABLATION_AXIS", "ABLATION_BASE"]

#: The matrix axis that sets the identification's noise level (a multiplier of the measurement chain).
NOISE_AXIS = "ident_noise"
#: The rig matrix's axis of switched-off effects, and its value with every effect on.
ABLATION_AXIS = "effects"
ABLATION_BASE = "all"
#: Model axis values whose controller uses identified models, and whether their identification has the symmetry ties.
IDENTIFIED_MODELS = {"complete": False, "reduced": False, "consistent": False,
                     "complete-simp": True, "reduced-simp": True, "consistent-simp": True,
                     "complete-reid": False, "reduced-reid": False}
#: Model axis values identified on the rig with the run's effect off (the ablation's whole procedure).
REIDENTIFIED_MODELS = ("complete-reid", "reduced-reid")


def model_kind(model: str) -> str:
    """The model file a model axis value runs: ``complete``, ``reduced`` or ``consistent`` (``""``: none)."""
    kind = model.split("-")[0]
    return kind if model in IDENTIFIED_MODELS else ""


def missing_model2(matrix, idents) -> list[dict]:
    """Exclusions (``[[exclude]]`` entries) of the Model 2 runs of identifications that found no feasible set."""
    by = {(s.prototype, str(s.seed), s.level, s.simplify, s.effects): s for s in idents}
    out = []
    for run in matrix.runs:
        model = run.coord("model")
        if model_kind(model) != "reduced":
            continue
        effects = run.coord(ABLATION_AXIS, ABLATION_BASE) if model in REIDENTIFIED_MODELS else ABLATION_BASE
        s = by.get((run.coord("prototype"), run.coord("seed", "0"), run.coord(NOISE_AXIS, "1"), IDENTIFIED_MODELS[model],
                    effects))
        if s is not None and not s.feasible_found:
            out.append({k: v for k, v in run.coords})
    return out


def default_matrix() -> Path:
    """The repository's ``scenarios/paper/matrix.toml``."""
    from workbench.robot.prototype import scenarios_dir

    return scenarios_dir() / "paper" / "matrix.toml"


def noise_sweep_matrix() -> Path:
    """The repository's ``scenarios/paper/noise_sweep.toml``."""
    from workbench.robot.prototype import scenarios_dir

    return scenarios_dir() / "paper" / "noise_sweep.toml"


def rig_matrix() -> Path:
    """The repository's ``scenarios/rig/matrix.toml``: the paper's Section V on the rig, with the ablation."""
    from workbench.robot.prototype import scenarios_dir

    return scenarios_dir() / "rig" / "matrix.toml"


@dataclass(frozen=True)
class StudyOptions:
    """How a study runs.

    Attributes
    ----------
    matrix : Path
        The study matrix.
    output : Path
        Output folder: ``runs/``, ``identification/``, ``summary.csv``, ``index.html``.
    workers : int
        Local worker processes (identifications and runs).
    scheduler : str or None
        A Dask scheduler address for the runs.
    fmu_dir : Path or None
    force : bool
        Rerun runs that already have results.
    progress : str
        ``"auto"``, ``"on"`` or ``"off"``.
    only : dict
        Axis name -> value names to keep.
    report_only : bool
        Run nothing: write the report from what the output folder holds.
    timeout : float or None
        Wall-clock limit per run (s): a run past it fails, naming the FMU.
    isolate : bool
        Step each run's FMUs in a child of its worker (a crashing FMU fails that run only).
    robustness_draws : int
        Draws per model of the robustness section (:mod:`.robustness`: Models 1-3 of the first seed per
        prototype, in the matrix's base scenario; into ``output/robustness/``); 0: none, the default.
        Off by default for time: 50 draws add 3 x 3 x 52 runs of 10 s to the study's 180 (about three
        times its runtime), against the study's time targets; ``workbench study --robustness-draws 50``.
    """

    matrix: Path = field(default_factory=default_matrix)
    output: Path = Path("runs/paper")
    workers: int = 2
    scheduler: str | None = None
    fmu_dir: Path | None = None
    force: bool = False
    progress: str = "auto"
    only: dict = field(default_factory=dict)
    report_only: bool = False
    timeout: float | None = None
    isolate: bool = True
    robustness_draws: int = 0


@dataclass(frozen=True)
class StudyResult:
    """A finished study.

    Attributes
    ----------
    batch : BatchResult
    identifications : list of IdentificationSummary
        The identifications the runs used.
    index : Path
        The report.
    identification_time_s, wall_time_s : float
    """

    batch: object
    identifications: list
    index: Path
    identification_time_s: float
    wall_time_s: float


def _variables(out: Path) -> dict[str, str]:
    return {"identified": str((out / "identification" / "models").resolve()), NOISE_AXIS: "1"}


def study_jobs(matrix) -> list:
    """The identifications a loaded study matrix needs (its runs of identified models), in run order."""
    from workbench.errors import ScenarioError
    from workbench.study.identified import IdentificationJob

    jobs: dict = {}
    for run in matrix.runs:
        model = run.coord("model")
        if model not in IDENTIFIED_MODELS:
            continue
        seed = run.coord("seed", "0")
        try:
            s = int(seed)
        except ValueError:
            raise ScenarioError(f"{matrix.path}: axes.seed: whole numbers (they seed the identification), got {seed!r}") from None
        level = run.coord(NOISE_AXIS, "1")
        try:
            if not float(level) >= 0:
                raise ValueError
        except ValueError:
            raise ScenarioError(f"{matrix.path}: axes.{NOISE_AXIS}: noise levels >= 0, got {level!r}") from None
        effects = run.coord(ABLATION_AXIS, ABLATION_BASE) if model in REIDENTIFIED_MODELS else ABLATION_BASE
        jobs.setdefault(IdentificationJob(run.coord("prototype"), s, level, simplify=IDENTIFIED_MODELS[model],
                                          effects=effects), None)
    return list(jobs)


def run_study(options: StudyOptions = StudyOptions(), progress: Callable[[str], None] | None = None) -> StudyResult:
    """Identify, run and report a study matrix.

    Raises
    ------
    ScenarioError
        For a bad matrix (before anything runs).
    IdentificationError
        When an identification fails.
    """
    from workbench.batch.execute import BatchOptions, collect_batch, run_matrix
    from workbench.batch.matrix import load_matrix
    from workbench.errors import ScenarioError
    from workbench.study.identified import identify_all, read_summary
    from workbench.study.study_report import StudyReportOptions, write_study_report

    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    if options.workers < 1:
        raise ScenarioError(f"--workers {options.workers}: expected 1 or more")
    out = Path(options.output)
    variables = _variables(out)
    matrix = load_matrix(options.matrix, only=options.only, variables=variables)
    from workbench.output_dirs import claim_output_dir

    claim_output_dir(out, "study folder")  # before the identifications: one study writes a folder
    if "model" not in matrix.axis_names or "prototype" not in matrix.axis_names:
        raise ScenarioError(f"{matrix.path}: axes: a study matrix needs the axes prototype and model "
                            "(run other matrices with `workbench batch`)")
    jobs = study_jobs(matrix)
    models_root = Path(variables["identified"])
    if options.report_only:
        idents = [s for s in (read_summary(models_root, j) for j in jobs) if s is not None]
    else:
        say(f"phase 1 of 3: the identifications ({len(jobs)} model pair{'' if len(jobs) == 1 else 's'}, "
            "those up to date reused)")
        idents = identify_all(jobs, out / "identification" / "data", models_root, options.workers,
                              str(options.fmu_dir) if options.fmu_dir else None, say)
    t_id = time.perf_counter() - t0
    # a seed whose loop found no feasible set has no Model 2: its Model 2 runs are not run (the report says so)
    exclude = missing_model2(matrix, idents)
    if exclude:
        say(f"no Model 2 for {len({(e['prototype'], e.get('seed'), e.get(NOISE_AXIS)) for e in exclude})} "
            f"identification(s): their {len(exclude)} Model 2 runs are left out")
    if options.report_only:
        batch = collect_batch(options.matrix, out, only=options.only, variables=variables, exclude=exclude)
    else:
        bopts = BatchOptions(workers=options.workers, scheduler=options.scheduler, fmu_dir=options.fmu_dir,
                             force=options.force, progress=options.progress, timeout=options.timeout,
                             isolate=options.isolate)
        say(f"phase 2 of 3: the matrix {matrix.name} ({len(matrix.runs)} runs, those up to date reused)")
        batch = run_matrix(options.matrix, out, bopts, only=options.only, variables=variables, exclude=exclude)
        if options.robustness_draws > 0:
            _robustness(batch, idents, models_root, out, options, bopts, say)
    say("phase 3 of 3: the report")
    index = write_study_report(batch, idents, StudyReportOptions(models_root, t_id, out / "robustness",
                                                                    workers=options.workers))
    return StudyResult(batch, idents, index, t_id, time.perf_counter() - t0)


def _robustness(batch, idents, models_root: Path, out: Path, options: StudyOptions, bopts, say) -> None:
    """The robustness section's runs: Models 1-3 of the first seed of each prototype (not the rig's)."""
    from workbench.study.identified import is_rig
    from workbench.study.robustness_study import study_robustness

    from dataclasses import replace

    seeds = sorted({s.seed for s in idents if not s.simplify and s.effects == ABLATION_BASE and s.level == "1"})
    protos = sorted({s.prototype for s in idents if not s.simplify and not is_rig(s.prototype)})
    if seeds and protos:
        study_robustness(models_root, protos, seeds[0], out / "robustness", batch.matrix.base, options.robustness_draws,
                         replace(bopts, progress="off" if options.progress == "off" else bopts.progress), say)
