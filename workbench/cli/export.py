"""The ``workbench export controller|ssp`` subcommands: a controller FMU or a scenario as SSP, for other tools.

``workbench export controller`` builds a :class:`~workbench.fmu.export_request.ControllerExport`
from its options and calls :func:`workbench.fmu.portable_export.export_controller`
(the portable pythonfmu FMU) or, with ``--native``,
:func:`workbench.fmu.native_export.export_native_controller` (a C FMU, FMI 2.0
or, with ``--fmi 3``, 3.0). ``workbench export ssp`` calls
:func:`workbench.cosim.ssp_export.export_ssp`.
"""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["add_subcommand", "controller_main", "ssp_main", "parse_gains"]


def add_subcommand(subparsers) -> None:
    """Add ``workbench export controller ...`` and ``workbench export ssp ...``."""
    p = subparsers.add_parser("export", help="export a controller FMU or a scenario as SSP for other tools",
                              description="Export the workbench's controller as a portable FMU, or a scenario as SSP.")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    c = sub.add_parser("controller", help="a portable FMI 2.0 co-simulation controller FMU (numpy only at run time)")
    c.add_argument("--variant", required=True, help="pd | pdplus | computed_torque")
    c.add_argument("--model", default=None, help="dynamic model file (e.g. models/identified/prototype2/reduced.toml)")
    c.add_argument("--gains", nargs=2, type=float, metavar=("KP", "KD"), default=None,
                   help="Kp and Kd for every joint (default: the paper's 2.5e5 N/m, 2.5e4 N s/m; "
                        "computed_torque: 2500 1/s2, 100 1/s)")
    c.add_argument("--kp", default=None, help="per-joint Kp, comma separated (overrides --gains)")
    c.add_argument("--kd", default=None, help="per-joint Kd, comma separated (overrides --gains)")
    c.add_argument("--prototype", default=None, help="prototype geometry (default: the model's prototype)")
    c.add_argument("--friction", default="model",
                   help="friction compensation: model (the model's Fc, Fv columns) | none (default: model)")
    c.add_argument("--native", action="store_true",
                   help="a native C FMU (generated from the model, compiled with gcc; no Python at run time)")
    c.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of a --native FMU: 2 (default) or 3; the portable FMU is FMI 2.0")
    c.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    c.set_defaults(func=controller_main)
    s = sub.add_parser("ssp", help="a scenario as an SSP 1.0 archive (FMUs and files inside)")
    s.add_argument("scenario", help="scenario TOML file")
    s.add_argument("-o", "--output", required=True, help="the .ssp file to write")
    s.add_argument("--fmu-dir", default=None,
                   help="where the workbench's FMUs are built (default: $WORKBENCH_FMU_DIR; in a source "
                        "checkout its fmus/, else ~/.cache/workbench-3prs/fmus)")
    s.set_defaults(func=ssp_main)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def parse_gains(text: str | None, name: str) -> tuple[float, ...] | None:
    """``--kp``/``--kd``: comma-separated numbers (None when the option is not given)."""
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise WorkbenchError(f"--{name}: comma-separated numbers, got {text!r}") from None


def controller_main(args) -> int:
    """Export the controller ``args`` describes; print where it went; return 0."""
    from workbench.fmu.export_request import ControllerExport
    from workbench.robot.prototype import data_path

    kp = parse_gains(args.kp, "kp") or (None if args.gains is None else (args.gains[0],))
    kd = parse_gains(args.kd, "kd") or (None if args.gains is None else (args.gains[1],))
    exp = ControllerExport(args.variant, data_path(args.model) if args.model else None, kp, kd, args.prototype,
                           args.friction)
    if args.fmi == 3 and not args.native:
        raise WorkbenchError("--fmi 3: only with --native (the portable pythonfmu controller FMU is FMI 2.0)")
    if args.native:
        from workbench.fmu.native_export import export_native_controller

        res = export_native_controller(exp, args.output, fmi_version=args.fmi)
        ops, fk = res.operations, res.fk_operations
        print(f"native controller FMU (FMI {args.fmi}.0, {args.variant}, {len(res.columns)} model parameters): "
              f"{res.path}")
        print(f"  model forces: {ops.additions} +/-, {ops.multiplications} x/div, {ops.functions} functions; "
              f"FK Newton step: {fk.additions} +/-, {fk.multiplications} x/div, {fk.functions} functions")
        return 0
    from workbench.fmu.portable_export import export_controller

    out = export_controller(exp, args.output)
    print(f"controller FMU ({args.variant}): {out}")
    return 0


def ssp_main(args) -> int:
    """Write the scenario of ``args`` as an SSP archive; print where; return 0."""
    from workbench.cosim.ssp_export import export_ssp
    from workbench.robot.prototype import data_path

    out = export_ssp(data_path(args.scenario), args.output, fmu_dir=args.fmu_dir)
    print(f"SSP archive: {out}")
    return 0
