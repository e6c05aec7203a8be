"""The study's figures: Figs. 4, 5, 6, 8 and 9 beside the paper's, each as PNG bytes and a caption.

Each figure function returns ``(png or None, caption)``; the report draws
them through :func:`workbench.batch.run_figures.drawn`, so a figure that cannot
be made is said in the report and on stderr.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.batch.run_figures import first_ok_run, joint_error_png, png_bytes, pyplot, read_results_csv
from workbench.study.page import MODEL_LABELS, num_key
from workbench.study.study_run import ABLATION_AXIS, ABLATION_BASE

__all__ = ["figure_prototype", "pick_run", "describe_run", "trajectory_files", "fig5", "fig6", "fig8", "fig9"]


def figure_prototype(prototype, q=(0.30, 0.20, 0.26), dpi: int = 110) -> bytes:
    """Fig. 4 analogue: the virtual prototype at a pose (rails, sliders, rods, platform), matplotlib 3D, at ``dpi``."""
    from workbench.batch.robot_drawing import RobotDrawing
    from workbench.robot import kinematics as kin

    plt = pyplot()
    g = prototype.geometry
    cfg = kin.forward_kinematics(g, np.asarray(q, float))
    fig = plt.figure(figsize=(7.5, 7))
    ax = fig.add_subplot(projection="3d")
    drawing = RobotDrawing(ax, g)
    drawing.set_pose(cfg)
    drawing.set_view(float(cfg.joints[0, :, 2].max()))
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.set_title(f"{prototype.name} at q = {', '.join(f'{x:.2f}' for x in q)} m "
                 f"(roll {np.degrees(cfg.rpy[0, 0]):.1f}, pitch {np.degrees(cfg.rpy[0, 1]):.1f} deg)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    return png_bytes(fig, dpi)


def pick_run(batch, **want):
    """The first ok run matching ``want``; the noise level 1 and the whole rig unless ``want`` says otherwise."""
    want.setdefault(ABLATION_AXIS, ABLATION_BASE)
    return first_ok_run(batch.outcomes, {"ident_noise": "1", ABLATION_AXIS: ABLATION_BASE}, **want)


def describe_run(o) -> str:
    """What a run is, in words: its controller and model, prototype, test trajectory and seed."""
    c = o.coords
    model = c.get("model", "")
    label = MODEL_LABELS.get(model, model)
    text = (f"{label} on Prototype {c.get('prototype', '')}" if model in ("true", "true-linear", "pd")
            else f"PD+ with {label} on Prototype {c.get('prototype', '')}")
    if "trajectory" in c:
        text += f", test trajectory {c['trajectory']}"
    if "seed" in c:
        text += (f", seed {c['seed']} (the loop's sensor noise" + ("" if model in ("true", "true-linear", "pd")
                                                                  else " and the identification") + ")")
    if c.get("ident_noise", "1") != "1":
        text += f", identification noise level {c['ident_noise']}"
    return text


def fig5(batch, models_root: Path, protos) -> tuple[bytes | None, str]:
    """Fig. 5 analogue: the force applied to slider 1 against the seed's models' inverse-dynamics prediction."""
    from workbench.robot.dynamic_model import load_model
    from workbench.robot.prototype import load_prototype
    from workbench.study.identified import IdentificationJob, model_folder

    p = protos[-1]  # the last prototype of the results (the paper's figure shows its Prototype 3)
    o = pick_run(batch, prototype=p, model="true")
    if o is None:
        return None, "Fig. 5 analogue: needs an ok run of PD+ with the true model"
    t, cols = read_results_csv(batch.out_dir / "runs" / o.run_id / "results.csv")
    need = [f"plant.q{i}" for i in (1, 2, 3)] + [f"plant.dq{i}" for i in (1, 2, 3)] + ["ctrl.tau1"]
    if not all(n in cols for n in need):
        return None, f"Fig. 5 analogue: run {o.run_id} does not record {', '.join(n for n in need if n not in cols)}"
    proto = load_prototype(p)
    q = np.column_stack([cols[f"plant.q{i}"] for i in (1, 2, 3)])
    dq = np.column_stack([cols[f"plant.dq{i}"] for i in (1, 2, 3)])
    ddq = np.gradient(dq, t, axis=0)
    seed = o.coords.get("seed", "0")
    folder = model_folder(models_root, IdentificationJob(p, int(seed), "1"))
    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(13, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    f_app = cols["ctrl.tau1"]
    ax.plot(t, f_app, color="k", lw=2.2, label="virtual prototype: applied force")
    styles = {"complete": ("tab:red", "--"), "reduced": ("tab:blue", "-")}
    for kind, (color, ls) in styles.items():
        f = folder / f"{kind}.toml"
        if f.is_file():
            pred = load_model(f).forces(proto.geometry, q, dq, ddq)[:, 0]
            ax.plot(t, pred, ls, color=color, lw=1.3, label=f"{MODEL_LABELS[kind]} prediction")
            ax2.plot(t, pred - f_app, ls, color=color, lw=1.1, label=f"{MODEL_LABELS[kind]} - applied")
    steady = f_app[t > t[0] + 0.3]
    if steady.size:
        lo, hi = np.percentile(steady, [0.5, 99.5])
        pad = 0.12 * (hi - lo + 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel("actuator 1 force (N)")
    ax2.set_ylabel("prediction error (N)")
    ax2.set_xlabel("time (s)")
    ax2.axhline(0, color="k", lw=0.6)
    for a in (ax, ax2):
        a.legend(fontsize=8, loc="upper right")
        a.grid(alpha=0.3)
    ax.set_title(f"Fig. 5 analogue: actuator 1 of prototype {p}, trajectory {o.coords.get('trajectory', '')}", fontsize=10)
    return png_bytes(fig), (f"{describe_run(o)}: the force applied to slider 1 against the inverse-dynamics "
                            f"prediction of the models identified with seed {seed}, from the plant's positions and "
                            "velocities (accelerations by central differences); below, each prediction's error.")


def trajectory_files(batch) -> dict[str, Path]:
    """The trajectory file of each value of the matrix's ``trajectory`` axis (from the runs' scenarios)."""
    from workbench.cosim.scenario_file import load_scenario

    out: dict[str, Path] = {}
    for run in batch.matrix.runs:
        name = run.coord("trajectory")
        if not name or name in out:
            continue
        sc = load_scenario(batch.out_dir / "runs" / run.run_id / "scenario.toml")
        for spec in sc.fmus:
            v = spec.parameter_dict().get("trajectory_file")
            if v:
                out[name] = Path(v)
    return out


def fig6(batch) -> tuple[bytes | None, str]:
    """Fig. 6 analogue: the test trajectories' slider positions and the platform's roll and pitch (Prototype 1's geometry)."""
    from workbench.batch.tracking_trajectories import fk_path
    from workbench.robot import load_prototype
    from workbench.robot.trajectory import load_trajectory

    files = trajectory_files(batch)
    if not files:
        return None, "the matrix has no trajectory axis"
    g = load_prototype(1).geometry
    plt = pyplot()
    n = len(files)
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.3 * n), squeeze=False)
    for k, (name, f) in enumerate(sorted(files.items(), key=lambda kv: num_key(kv[0]))):
        tr = load_trajectory(f)
        t = np.linspace(0, tr.period, 1001)
        q, dq, _ = tr.evaluate(t)
        cfg = fk_path(g, q.T)
        ax = axes[k, 0]
        for i in range(3):
            ax.plot(t, q[i] * 1000, label=f"q{i + 1}")
        ax.set_ylabel("mm")
        ax.set_title(f"trajectory {name}: slider positions (peak speed {np.abs(dq).max() * 1000:.0f} mm/s)", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
        ax = axes[k, 1]
        ax.plot(t, np.degrees(cfg.rpy[:, 0]), label="roll")
        ax.plot(t, np.degrees(cfg.rpy[:, 1]), label="pitch")
        ax.set_ylabel("deg")
        ax.set_title(f"trajectory {name}: platform roll and pitch", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout(h_pad=1.2)  # room for each row's titles above the tick labels of the row before
    return png_bytes(fig), "Fig. 6 analogue: the test trajectories (eq. 15, nH = 11) and the tilt they give the platform."


_STYLES = (("o", "-"), ("s", "--"), ("^", ":"), ("D", "-."), ("v", (0, (5, 1, 1, 1))))


def fig8(idents, protos) -> tuple[bytes | None, str]:
    """Fig. 8 analogue: the held-out force error along the reduction path, one panel per prototype, every seed.

    The x axis is the number of parameters (integer ticks, from Model 1's size
    down to one); each seed's path has its own marker and line style; Model 2,
    the size the loop chose, is marked on its path and labelled with its size.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    paths = {}
    for p in protos:
        s = sorted((x for x in idents if x.prototype == p and x.level == "1" and not x.simplify
                    and getattr(x, "effects", "all") == "all" and x.reduction_sizes), key=lambda x: x.seed)
        if s:
            paths[p] = s
    if not paths:
        return None, "Fig. 8 analogue: no identification summaries"
    plt = pyplot()
    fig, axes = plt.subplots(1, len(paths), figsize=(max(6.0, 4.6 * len(paths)), 4.4), sharey=True, squeeze=False)
    top = max(max(x.reduction_sizes) for s in paths.values() for x in s)
    for ax, (p, seeds) in zip(axes[0], paths.items()):
        for k, x in enumerate(seeds):
            marker, ls = _STYLES[k % len(_STYLES)]
            sizes = np.asarray(x.reduction_sizes)
            err = 100 * np.asarray(x.reduction_errors)
            line = ax.plot(sizes, err, marker=marker, ls=ls, ms=4, lw=1.2, mfc="none",
                           label=f"seed {x.seed}: " + (f"Model 2 = {x.reduced_size}" if x.feasible_found
                                                           else "no feasible set (no Model 2)"))[0]
            if not x.feasible_found:  # the loop reached its floor: no Model 2 to mark
                continue
            at = np.flatnonzero(sizes == x.reduced_size)
            y = float(err[at[0]]) if at.size else 100 * float(x.held_out_error[1])
            ax.plot([x.reduced_size], [y], marker="*", ms=15, color=line.get_color(), mec="k", mew=0.6, ls="none")
            ax.annotate(f"{x.reduced_size}", (x.reduced_size, y), xytext=(0, 9 + 9 * k), textcoords="offset points",
                        ha="center", fontsize=8, color=line.get_color(), fontweight="bold")
        ax.axvline(12, color="0.5", ls=":", lw=1)
        ax.text(12, 0.02, " the paper's Model 2 (12)", transform=ax.get_xaxis_transform(), rotation=90,
                va="bottom", ha="right", fontsize=7, color="0.35")
        ax.set_xlim(top + 0.7, 0.3)  # the path runs from Model 1's size (left) down to one parameter
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=min(top, 15)))
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
        ax.set_xlabel("number of parameters")
        ax.set_title(f"Prototype {p}", fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
    axes[0][0].set_ylabel("held-out relative force error (%)")
    seeds = sorted({x.seed for s in paths.values() for x in s})
    return png_bytes(fig), (f"Relative RMS force error on the held-out trajectory (the estimates against the "
                            f"plant's exact forces) at each step of the reduction loop, from Model 1's "
                            f"{top} parameters down to one, identification seed{'s' if len(seeds) > 1 else ''} "
                            f"{', '.join(map(str, seeds))}; the star and the number are Model 2, the size the loop "
                            "chose, the dotted line the paper's 12.")


def fig9(batch, protos) -> tuple[bytes | None, str]:
    """Fig. 9 analogue: joint 1's absolute error, Model 1 against Model 2, on the last prototype that has both."""
    for p in reversed(protos):
        a = pick_run(batch, prototype=p, model="complete")
        if a is None:
            continue
        b = pick_run(batch, prototype=p, model="reduced", trajectory=a.coords.get("trajectory", ""),
                     seed=a.coords.get("seed", ""))
        if b is None:
            continue
        title = (f"Fig. 9 analogue: joint 1 absolute error, prototype {p}, trajectory "
                 f"{a.coords.get('trajectory', '')}, seed {a.coords.get('seed', '')}")
        runs = [(o, MODEL_LABELS[o.coords["model"]], color) for o, color in ((a, "tab:red"), (b, "tab:blue"))]
        return joint_error_png(batch.out_dir, runs, title), (
            f"{describe_run(a)}, against the same with {MODEL_LABELS[b.coords['model']]}: the absolute tracking "
            "error of joint 1.")
    return None, "Fig. 9 analogue: needs ok runs of Model 1 and Model 2"
