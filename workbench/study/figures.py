"""The study's figures: Figs. 4, 5, 6, 8 and 9 beside the paper's, each as PNG bytes and a caption.

Each figure function returns ``(png or None, caption)``; the report draws
them through :func:`workbench.batch.figures.drawn`, so a figure that cannot
be made is said in the report and on stderr.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.batch.figures import first_ok_run, joint_error_png, png_bytes, pyplot, read_results_csv
from workbench.study.page import MODEL_LABELS, num_key
from workbench.study.run import ABLATION_AXIS, ABLATION_BASE

__all__ = ["figure_prototype", "pick_run", "trajectory_files", "fig5", "fig6", "fig8", "fig9"]


def figure_prototype(prototype, q=(0.30, 0.20, 0.26)) -> bytes:
    """Fig. 4 analogue: the virtual prototype at a pose (rails, sliders, rods, platform), matplotlib 3D."""
    from workbench.robot import kinematics as kin
    from workbench.robot.geometry import radial_axes

    plt = pyplot()
    g = prototype.geometry
    cfg = kin.forward_kinematics(g, np.asarray(q, float))
    u = radial_axes()
    s = np.asarray(cfg.joints)[0]
    fig = plt.figure(figsize=(7.5, 7))
    ax = fig.add_subplot(projection="3d")
    lo, hi = g.stroke
    for i in range(3):
        base = g.rb * u[i]
        ax.plot(*np.column_stack([base + [0, 0, lo - 0.05], base + [0, 0, hi + 0.05]]), color="0.35", lw=4,
                solid_capstyle="butt", label="rails" if i == 0 else None)
        b = base + [0, 0, q[i]]
        ax.scatter(*b, s=160, marker="s", color="tab:blue", label="sliders" if i == 0 else None)
        ax.plot(*np.column_stack([b, s[i]]), color="tab:orange", lw=3, label="rods" if i == 0 else None)
    tri = np.vstack([s, s[:1]])
    ax.plot(*tri.T, color="tab:green", lw=2)
    ax.add_collection3d(__import__("mpl_toolkits.mplot3d.art3d", fromlist=["Poly3DCollection"]).Poly3DCollection(
        [s], alpha=0.35, facecolor="tab:green", label="platform"))
    ax.scatter(*s.T, s=40, color="k", label="spherical joints")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1.6))
    ax.set_title(f"{prototype.name} at q = {', '.join(f'{x:.2f}' for x in q)} m "
                 f"(roll {np.degrees(cfg.rpy[0, 0]):.1f}, pitch {np.degrees(cfg.rpy[0, 1]):.1f} deg)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    return png_bytes(fig)


def pick_run(batch, **want):
    """The first ok run matching ``want``; the noise level 1 and the whole rig unless ``want`` says otherwise."""
    want.setdefault(ABLATION_AXIS, ABLATION_BASE)
    return first_ok_run(batch.outcomes, {"ident_noise": "1", ABLATION_AXIS: ABLATION_BASE}, **want)


def fig5(batch, models_root: Path, protos) -> tuple[bytes | None, str]:
    """Fig. 5 analogue: the force applied to slider 1 against the seed's models' inverse-dynamics prediction."""
    from workbench.robot.model import load_model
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
    return png_bytes(fig), (f"Run {o.run_id}: the force applied to slider 1 against the inverse-dynamics prediction of "
                       f"the seed-{seed} models from the plant's positions and velocities (accelerations by central "
                       "differences); below, each prediction's error.")


def trajectory_files(batch) -> dict[str, Path]:
    """The trajectory file of each value of the matrix's ``trajectory`` axis (from the runs' scenarios)."""
    from workbench.cosim.scenario import load_scenario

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
    from workbench.batch.test_trajectories import fk_path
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
    return png_bytes(fig), "Fig. 6 analogue: the test trajectories (eq. 15, nH = 11) and the tilt they give the platform."


def fig8(idents, protos) -> tuple[bytes | None, str]:
    """Fig. 8 analogue: the held-out force error along the reduction, first seed per prototype."""
    curves = {}
    for p in protos:
        s = sorted((x for x in idents if x.prototype == p and x.level == "1" and not x.simplify), key=lambda x: x.seed)
        if s and s[0].reduction_sizes:
            curves[p] = s[0]
    if not curves:
        return None, "Fig. 8 analogue: no identification summaries"
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(13, 4.5))
    for p, s in curves.items():
        line = ax.plot(s.reduction_sizes, 100 * np.array(s.reduction_errors), "o-", ms=4, label=f"Prototype {p}")[0]
        if s.feasible_found:
            ax.plot([s.reduced_size], [100 * s.held_out_error[1]], "*", ms=14, color=line.get_color(),
                    label=f"Prototype {p}: Model 2 ({s.reduced_size} parameters)")
    ax.set_xlabel("number of parameters")
    ax.set_ylabel("held-out relative force error (%)")
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("Fig. 8 analogue: force prediction error along the reduction (first seed per prototype)",
                 fontsize=10)
    return png_bytes(fig), ("Relative RMS force error on the held-out trajectory at each step of the reduction loop "
                       "(estimates against the plant's exact forces); the star is Model 2, the first feasible set.")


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
        return joint_error_png(batch.out_dir, runs, title), f"Runs {a.run_id} and {b.run_id}."
    return None, "Fig. 9 analogue: needs ok runs of Model 1 and Model 2"
