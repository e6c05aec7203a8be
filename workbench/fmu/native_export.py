"""The native controller FMU: the same law and interface as the portable export, as generated C.

:func:`export_native_controller` (``--native``, ``--fmi 3`` for FMI 3.0)
writes the law of a :class:`~workbench.fmu.export_request.ControllerExport`
as a native C FMU with :func:`workbench.fmu.native_build.write_native_controller`;
its interface is :func:`~workbench.fmu.controller_interface.controller_interface`,
the portable export's, so one replaces the other in a scenario or an SSP.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import WorkbenchError
from workbench.fmi.extract import temp_prefix
from workbench.fmu.export_request import ControllerExport, resolve_export, writable_output

__all__ = ["NativeExport", "export_native_controller"]


@dataclass(frozen=True)
class NativeExport:
    """A written native controller FMU and what its generated code costs.

    Attributes
    ----------
    path : Path
    columns : tuple of str
        Regressor columns of the model parameters the C code evaluates.
    operations : OperationCount
        Operations of the generated model forces (``W[:, columns] p``: M ddq + C + G + friction).
    fk_operations : OperationCount
        Operations of one Newton step of forward kinematics.
    """

    path: Path
    columns: tuple
    operations: object
    fk_operations: object


def export_native_controller(export: ControllerExport, output: str | os.PathLike, fmi_version: int = 2) -> NativeExport:
    """Build the native C controller FMU (:func:`workbench.fmu.native_build.write_native_controller`).

    ``fmi_version`` 2 writes FMI 2.0, 3 an FMI 3.0 co-simulation FMU with the
    same C core, variables and value references.

    Raises
    ------
    WorkbenchError
        For the bad inputs of :func:`resolve_export`, friction ``"prototype"`` (no native form),
        or an output that cannot be written; :class:`FMUError` when the C compiler fails.
    """
    from workbench.fmu.native_build import native_controller_source, write_native_controller

    out = writable_output(Path(output))
    if export.friction == "prototype":
        raise WorkbenchError("--friction: 'prototype' (the prototype's own nonlinear law) has no native form; "
                             "use 'model' or 'none'")
    r = resolve_export(export)
    gen = native_controller_source(r.spec, r.prototype.geometry)
    with tempfile.TemporaryDirectory(prefix=temp_prefix("export-native")) as tmp:
        built = write_native_controller(r.spec, r.prototype.geometry, Path(tmp) / "native.fmu", fmi_version=fmi_version)
        try:
            shutil.move(str(built), str(out))
        except OSError as exc:
            raise WorkbenchError(f"{out}: -o: a writable output file ({exc.strerror})") from None
    return NativeExport(out, gen.columns, gen.operations, gen.fk_operations)
