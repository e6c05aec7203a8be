"""The identification report of one prototype: Table VIII analogue, Fig. 8 analogue, as Markdown and self-contained HTML.

:func:`write_report` writes into a folder ``fig8.png`` (relative error of the
predicted forces on the held-out trajectory against the number of parameters,
as each is removed), ``parameters.csv`` (every base parameter: definition,
Model 1 value, std, true value), ``report.md`` and ``report.html`` (the same
content, self-contained: the figure embedded as a data URI), which also compare the
reduced set with the paper's (a platform first moment, the total moving
mass, and an ``Izz + lr^2 * mass`` term).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.experiments.pipeline import Identification
from workbench.identification.reduction import sign_kind

__all__ = ["paper_comparison", "write_identification_report", "html_path", "write_fig8", "plot_fig8", "parameter_rows"]


def _kinds(comb: dict) -> set[str]:
    out = set()
    for name in comb:
        i = len(name)
        while name[i - 1].isdigit():
            i -= 1
        out.add(name[:i])
    return out


def paper_comparison(result: Identification) -> list[str]:
    """Sentences comparing the reduced rigid-body set with Table VIII's three parameters."""
    base = result.base
    if result.reduction.reduced is None:
        return [f"- No Model 2: {result.reduction.describe()}; the paper's Model 2 keeps 12 of 28."]
    kept = result.reduction.reduced.kept
    rigid = [(base.keys[i], base.definitions[i]) for i in kept if not _kinds(base.combinations[i]) <= {"J", "Fc", "Fv"}]
    drives = [base.keys[i] for i in kept if _kinds(base.combinations[i]) <= {"J", "Fc", "Fv"}]
    lines = [
        f"- Model 2 keeps {len(kept)} of {base.rank} parameters: {len(rigid)} rigid-body and {len(drives)} drive "
        f"(J, friction) parameters; the paper's Model 2 keeps 12 of 28, three rigid-body parameters (Table VIII: "
        "my3 - sin(2pi/3) lm sum m_i, the sum of the 7 masses, Izz7 + lr^2 sum m_i) plus J and friction.",
        "- Kept rigid-body parameters: " + ("; ".join(f"{k} = {d}" for k, d in rigid) or "none") + ".",
        f"- Symmetry ties applied: {result.options.simplify.describe()}. Our base parameters are written on "
        "other columns than the paper's (its noncentroidal frames differ from ours), so a parameter compares with "
        "Table VIII by the physical quantities it combines, not by its name.",
    ]
    return lines


def plot_fig8(result: Identification, ax=None):
    """Draw the held-out relative force error against the number of parameters (Fig. 8 analogue) on ``ax``."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    from workbench.tables import axes

    ax = axes(ax)
    sizes = [len(s.kept) for s in result.reduction.steps]
    ax.semilogy(sizes, 100 * result.validation_error, "o-", label="held-out, measured (noisy, filtered)")
    ax.semilogy(sizes, 100 * result.validation_error_exact, "s--", ms=4, label="held-out, exact plant states")
    if result.reduction.reduced is not None:
        red = len(result.reduction.reduced.kept)
        ax.axvline(red, color="k", lw=0.8, ls=":")
        ax.plot([red], [100 * result.validation_error[result.reduction.reduced_index]], "*", ms=14, color="C0", mec="k",
                mew=0.6, label=f"Model 2 ({red} parameters)")
        ax.text(red, 0.98, f" Model 2 ({red})", va="top", fontsize=8, transform=ax.get_xaxis_transform())
    ax.set_xlabel("number of parameters in the model")
    ax.set_ylabel("relative RMS error of predicted forces (%)")
    ax.set_title(f"{result.prototype.name}: force prediction vs model size")
    ax.set_xlim(max(sizes) + 0.7, 0.3)  # from Model 1's size (left) down to one parameter
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=min(max(sizes), 15)))
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def write_fig8(result: Identification, path: str | Path) -> Path:
    """Write Fig. 8 (:func:`plot_fig8`) as a PNG file; return its path."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0))
    plot_fig8(result, fig.add_subplot())
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def parameter_rows(result: Identification) -> list[list]:
    """The rows of ``parameters.csv``, header first: every base parameter, Model 1's value and std, the true value."""
    base, tv = result.base, result.true_base
    comp, rdc = result.reduction.complete, result.reduction.reduced
    rows: list[list] = [["key", "definition", "model1_value", "model1_std", "model1_rel_std_pct", "true_value",
                         "in_model2"]]
    for i, key in enumerate(base.keys):
        rows.append([key, base.definitions[i], float(comp.result.values[i]), float(comp.result.std[i]),
                     float(comp.result.rel_std[i]), float(tv[i]), int(rdc is not None and i in rdc.kept)])
    return rows


def html_path(report: str | Path) -> Path:
    """The HTML report beside a Markdown report written by :func:`write_report`."""
    return Path(report).with_suffix(".html")


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _blocks(result: Identification) -> list[tuple]:
    """The report as blocks: ("h1"|"h2", text), ("p", text), ("ul", items), ("img", file, alt), ("table", header, align, rows)."""
    base = result.base
    red = result.reduction
    comp, rdc = red.complete, red.reduced
    tv = result.true_base
    opts = result.options
    data = ("noise-free plant states" if opts.noise_free else
            f"measured through the drives' chain, {result.complete.provenance.get('measurement', '')} "
            f"(seed {opts.noise.seed}); Butterworth {opts.filter.cutoff:g} Hz filtfilt, central differences, "
            f"decimation by {opts.filter.decimate}")
    b: list[tuple] = [
        ("h1", f"Identification of {result.prototype.name}"),
        ("p", f"Data: {len(opts.trajectories)} excitation trajectories ({', '.join(opts.trajectories)}), held-out "
              f"`{opts.validation}`; {data}; {result.n_samples} samples, equations below {opts.filter.min_speed} m/s left out."),
        ("p", f"Experiments: {opts.experiment.describe()}."),
        ("p", f"Symmetry ties (Fig. 1's simplification, an option): {opts.simplify.describe()}. Base parameters: rank {base.rank} "
              f"(pivoted QR, tolerance {base.tolerance:g}); condition number of the "
              f"weighted, normalised Model 1 regressor {comp.result.condition:.4g}."),
        ("h2", "Model 1 (complete) against the true base values"),
    ]
    rows = []
    for i, key in enumerate(base.keys):
        v, sd = comp.result.values[i], comp.result.std[i]
        rows.append([key, base.definitions[i], _fmt(v), _fmt(sd), f"{comp.result.rel_std[i]:.3g}", _fmt(tv[i]), f"{(v - tv[i]) / sd:.2f}"])
    b.append(("table", ["key", "definition", "value", "std", "rel std %", "true", "(value-true)/std"], "llrrrrr", rows))
    z = (comp.result.values - tv) / comp.result.std
    outside = [base.keys[i] for i in np.flatnonzero(np.abs(z) > 3)]
    b.append(("p", f"Outside 3 std: {', '.join(outside) if outside else 'none'}."))
    b.append(("h2", "Model 2 (reduced): the Table VIII analogue"))
    if rdc is not None:
        rows = [[base.keys[i], base.definitions[i], _fmt(rdc.result.values[j]), _fmt(rdc.result.std[j]),
                 f"{rdc.result.rel_std[j]:.3g}", _fmt(tv[i]), sign_kind(base.combinations[i])]
                for j, i in enumerate(rdc.kept)]
        b.append(("table", ["key", "definition", "value (its estimate)", "std", "rel std %", "true", "sign rule"],
                  "llrrrrl", rows))
    else:
        b.append(("p", f"None: {red.describe()}. The controller has no Model 2 for this identification."))
    b.append(("h2", "Model 3 (ours): Model 1 at the nearest physically consistent point"))
    c3 = result.consistent
    rows = [[base.keys[i], _fmt(comp.result.values[i]), _fmt(c3.values[i]), f"{result.consistent_check.point.shift_std[i]:+.3g}",
             _fmt(tv[i])] for i in range(base.rank)]
    b.append(("table", ["key", "Model 1", "Model 3", "shift (std)", "true"], "lrrrr", rows))
    b.append(("h2", "Feasibility"))
    sd = opts.sdp
    items = [f"The loop's check (the paper's reading), on the kept estimate as identified: the sign rule, then a "
             f"physically consistent set of standard parameters (every pseudo-inertia positive semidefinite, masses "
             f">= {sd.min_mass:g} kg, J, Fc, Fv >= 0) whose image equals the kept values, the removed base "
             "parameters free in that check (the controller sets them to zero). No slack."]
    for label, step in (("Model 1", comp), ("Model 2", rdc)):
        if step is None:
            continue
        text = "; ".join(f"{c.name}: {'holds' if c.feasible else 'fails (' + ', '.join(c.violations[:3]) + ')'}"
                         for c in step.checks)
        items.append(f"{label} ({len(step.kept)} parameters): {text}.")
    items.append(f"Loop: {red.describe()}.")
    eig = result.least_eigenvalue
    items.append(f"A separate check, the least eigenvalue of the rigid-body mass matrix M - diag(J) over "
                 f"{opts.eigen_poses} random workspace poses: Model 1 {eig['complete']:.4g} kg, "
                 + (f"Model 2 (removed parameters at zero) {eig['reduced']:.4g} kg, " if "reduced" in eig else "")
                 + f"Model 3 {eig['consistent']:.4g} kg, true parameters {eig['true']:.4g} kg.")
    b.append(("ul", items))
    b.append(("h2", "Reduction path (Fig. 1) and held-out force prediction (Fig. 8)"))
    b.append(("img", "fig8.png", "Fig. 8 analogue"))
    rows = []
    for k, step in enumerate(red.steps):
        worst = float(np.max(step.result.rel_std))
        feas = "yes" if step.feasible else ("no" if step.checks else "-")
        rem = base.keys[step.removed] if step.removed is not None else ""
        rows.append([str(len(step.kept)), rem, f"{worst:.3g}", feas, f"{100 * result.validation_error[k]:.4g}",
                     f"{100 * result.validation_error_exact[k]:.4g}"])
    b.append(("table", ["parameters", "removed next", "worst rel std %", "feasible", "held-out error % (measured)",
                        "held-out error % (exact)"], "rlrlrr", rows))
    m2 = (f"Model 2 {100 * result.validation_error[red.reduced_index]:.4g} % (exact data "
          f"{100 * result.validation_error_exact[red.reduced_index]:.4g} %), " if rdc is not None else "no Model 2, ")
    b.append(("p", f"Held-out relative RMS force error: Model 1 {100 * result.validation_error[0]:.4g} % "
                   f"(exact data {100 * result.validation_error_exact[0]:.4g} %), {m2}Model 3 "
                   f"{100 * result.consistent_error[0]:.4g} % (exact data {100 * result.consistent_error[1]:.4g} %)."))
    b.append(("h2", "Comparison with the paper's relevant parameters"))
    b.append(("ul", [line[2:] if line.startswith("- ") else line for line in paper_comparison(result)]))
    return b


def _markdown(blocks: list[tuple]) -> str:
    lines: list[str] = []
    for kind, *rest in blocks:
        if kind == "h1":
            lines += [f"# {rest[0]}", ""]
        elif kind == "h2":
            lines += [f"## {rest[0]}", ""]
        elif kind == "p":
            lines += [rest[0], ""]
        elif kind == "ul":
            lines += [f"- {item}" for item in rest[0]] + [""]
        elif kind == "img":
            lines += [f"![{rest[1]}]({rest[0]})", ""]
        elif kind == "table":
            header, align, rows = rest
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "|".join("---:" if a == "r" else "---" for a in align) + "|")
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            lines.append("")
    return "\n".join(lines)


def _inline(text: str) -> str:
    import html
    import re

    return re.sub(r"`([^`]*)`", r"<code>\1</code>", html.escape(text, quote=False))


_CSS = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:1em 0;font-size:90%}th,td{border:1px solid #bbb;padding:3px 7px}"
        "th{background:#eee}td.r{text-align:right;font-variant-numeric:tabular-nums}code{background:#f3f3f3}"
        "img{max-width:100%}")


def _html(blocks: list[tuple], folder: Path) -> str:
    """Self-contained HTML: the figures embedded as base64 data URIs."""
    import base64
    import html

    title = next((rest[0] for kind, *rest in blocks if kind == "h1"), "Identification report")
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for kind, *rest in blocks:
        if kind in ("h1", "h2"):
            parts.append(f"<{kind}>{_inline(rest[0])}</{kind}>")
        elif kind == "p":
            parts.append(f"<p>{_inline(rest[0])}</p>")
        elif kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in rest[0]) + "</ul>")
        elif kind == "img":
            data = base64.b64encode((folder / rest[0]).read_bytes()).decode("ascii")
            parts.append(f'<p><img alt="{html.escape(rest[1])}" src="data:image/png;base64,{data}"></p>')
        elif kind == "table":
            header, align, rows = rest
            parts.append("<table><thead><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header) + "</tr></thead><tbody>")
            for r in rows:
                parts.append("<tr>" + "".join(f'<td class="{a}">{_inline(c)}</td>' for a, c in zip(align, r)) + "</tr>")
            parts.append("</tbody></table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_identification_report(result: Identification, out_dir: str | Path) -> Path:
    """Write ``report.md``, ``report.html`` (self-contained), ``parameters.csv`` and ``fig8.png``; return the Markdown's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_fig8(result, out / "fig8.png")
    header, *rows = parameter_rows(result)
    with open(out / "parameters.csv", "w") as fh:
        fh.write(",".join(header) + "\n")
        for key, definition, *values in rows:
            fh.write(f"{key},\"{definition}\"," + ",".join(repr(v) for v in values) + "\n")
    blocks = _blocks(result)
    path = out / "report.md"
    path.write_text(_markdown(blocks))
    (out / "report.html").write_text(_html(blocks, out))
    return path
