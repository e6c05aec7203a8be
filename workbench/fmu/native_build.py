"""Native controller FMUs: C code generated from the robot model, compiled, no Python at run time.

:func:`write_native_controller` turns a :class:`~workbench.control.spec.ControllerSpec`
(variant, gains, a dynamic model) and a geometry into an FMI 2.0
co-simulation FMU whose binary is compiled C:

* forward kinematics: the generated Newton loop of
  :func:`workbench.robot.codegen.fk_newton_loop`, warm-started from the
  previous step and retried from the level pose, as the Python controller does;
* the control laws of :mod:`workbench.control.laws` traced with the model's
  forces ``W[:, columns] @ p`` (:func:`law_program`: common subexpressions
  eliminated, zero terms folded), the gains, smoothing velocity and the
  parameter values ``p`` as inputs (the FMU's parameters), evaluated in
  ``fmi2DoStep`` from the inputs at the start of the step, as the Python
  controller FMU does.

The C written by hand is glue, in C files next to this module: the fixed
declarations (``native_controller.h``), the core's buffers, input checks and
messages (``native_controller.c``) and the FMI functions (``native_fmi2.c``,
``native_fmi3.c``); the generated source is those with the generated
constants, kinematics and laws between them, one file.

One interface with the portable Python export
(:func:`workbench.fmu.controller_interface.controller_interface`): the same variable
names, value references and order, start values, units and parameters
(gains, geometry, smoothing velocity, the model's values ``theta_<key>``, and
the String parameters ``variant`` and ``friction_compensation``, both
switched at run time), so one replaces the other in a scenario or an SSP
without rewiring. One difference, by construction: the geometry is folded
into the generated code, so the native FMU refuses (``fmi2Error`` at the end
of initialisation, one message) a geometry other than the one it was
generated for, where the portable one follows its geometry parameters.

Start-up, as the portable Python export: the inputs start at the level home
pose at rest; ``tau`` is ``initial="calculated"``: in initialisation mode a
``fmi2GetReal`` after any ``fmi2SetReal`` computes the law from the values
then set (forward kinematics from the home guess), and
``fmi2ExitInitializationMode`` fixes it, so a Jacobi master's first step
applies the law of the initial state. ``ModelStructure`` declares no direct
feedthrough (tau changes only in ``fmi2DoStep``).

Faults, the same semantics as the portable Python export (whose pythonfmu
wrapper cannot return ``fmi2Error``): a fault in a step (non-finite input,
forward kinematics that does not converge) is logged with status error under
the declared category ``logStatusError`` and the step returns
``fmi2Discard``; every later step returns ``fmi2Discard`` too, logging the
first fault again. A fault at the end of initialisation (non-positive gains,
a start pose outside the workspace) is logged the same way and returns
``fmi2Error`` (the Python export: ``fmi2Fatal``).

The GUID is derived from the generated C source and the model description
(gains, smoothing velocity, model values, geometry), so the same export
gives the same GUID and any change gives another.

The FMU carries its C sources too, so ``fmpy compile`` rebuilds it on another
platform.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from workbench.errors import FMUError
from workbench.fmu.structure import GUID_NAMESPACE
from workbench.control.laws import VARIANTS, control_forces, pd_forces
from workbench.fmu.native_description import native_model_description
from workbench.fmu.native_fmi import BUILD_DESCRIPTION
from workbench.robot.codegen import fk_newton_loop, home_rod_angle, regressor_program, trace_model_forces
from workbench.robot.friction import smooth_sign
from workbench.robot.prototype import Geometry
from workbench.robot.tracer import OperationCount, Program, Tape

__all__ = ["NativeController", "law_program", "native_controller_source", "write_native_controller"]

_INPUTS = [f"{n}{i}" for n in ("q", "dq", "qd", "dqd", "ddqd") for i in (1, 2, 3)]
_UNITS = {"q": "m", "dq": "m/s", "qd": "m", "dqd": "m/s", "ddqd": "m/s2"}


@dataclass(frozen=True)
class NativeController:
    """What :func:`native_controller_source` generated.

    Attributes
    ----------
    model_identifier : str
    c_source : str
    model_description : str
    columns : tuple of str
        Regressor columns of the model parameters ``theta_<key>`` (in their order).
    operations : OperationCount
        Operations of the generated model evaluation (forces).
    fk_operations : OperationCount
        Operations of one Newton step of forward kinematics.
    """

    model_identifier: str
    c_source: str
    model_description: str
    columns: tuple[str, ...]
    operations: OperationCount
    fk_operations: OperationCount


#: The generated head of the controller's source: what the hand-written C (native_controller.h) needs first.
_GENERATED_HEAD = """/* Generated by the workbench: %(variant)s controller, model %(model_name)s. Do not edit. */
#include "%(api_header)s"
#define N_MODEL %(n_model)d
#define N_VARIANTS %(n_variants)d
"""

#: The generated constants, after native_controller.h (they use its NR), before the generated functions.
_GENERATED_DATA = """
static const double GEOMETRY[6] = {%(geometry)s};
static const int FRICTION_COLUMN[N_MODEL + 1] = {%(friction_columns)s};
static const int DEFAULT_VARIANT = %(variant_index)d, DEFAULT_FRICTION = %(friction_on)d;
static const double START[NR] = {%(starts)s};
static const char GUID[] = "%(guid)s";

static const double PHI_HOME = %(phi_home)r;
static const double STROKE_LO = %(stroke_lo)r, STROKE_HI = %(stroke_hi)r;

"""


def c_file(name: str) -> str:
    """The text of one of the hand-written C files next to this module (``native_controller.c``, ...).

    A line ``#include "X.inc"`` (a fragment the native FMUs share, its comment on the same line) is replaced by
    the text of ``X.inc``, so that the controller's generated source stays one self-contained file.
    """
    from importlib.resources import files

    out: list[str] = []
    for line in (files("workbench.fmu") / name).read_text().splitlines(keepends=True):
        if line.startswith('#include "') and '.inc"' in line:
            out.append((files("workbench.fmu") / line.split('"')[1]).read_text())
        else:
            out.append(line)
    return "".join(out)




def law_program(geometry: Geometry, variant: str, columns) -> Program:
    """Program of a control law (:mod:`workbench.control.laws`) with its gains and model values as inputs.

    Inputs ``u0..14`` (``q, dq, qd, dqd, ddqd``), ``kp0..2``, ``kd0..2``,
    ``eps`` (the smoothing velocity of the Coulomb columns' sign),
    ``phi0..2`` (the rod angles at ``q``) and ``p0..`` (the model's values of
    the regressor ``columns``); outputs ``tau0..2``.
    """
    tape = Tape()
    u, kp, kd = tape.inputs("u", 15), tape.inputs("kp", 3), tape.inputs("kd", 3)
    eps, phi, p = tape.input("eps"), tape.inputs("phi", 3), tape.inputs("p", len(columns))
    q, dq, qd, dqd, ddqd = u[0:3], u[3:6], u[6:9], u[9:12], u[12:15]
    sg = [smooth_sign(v, eps, tape) for v in dq]

    def model_forces(ddq):
        return trace_model_forces(tape, geometry, q, phi, dq, ddq, sg, columns, p)

    tau = control_forces(variant, pd_forces(kp, kd, q, dq, qd, dqd), ddqd, model_forces)
    return tape.program(tau, [*u, *kp, *kd, eps, *phi, *p])


def native_controller_source(spec, geometry: Geometry, model_identifier: str = "NativeController",
                             fmi_version: int = 2, fold_model: bool = False,
                             parametric: bool = False) -> NativeController:
    """Generate the C source and model description of a native controller FMU.

    Parameters
    ----------
    spec : ControllerSpec
        Variant, gains and model. Friction compensation ``"model"`` keeps the
        model's ``Fc, Fv`` columns, ``"none"`` drops them; ``"prototype"``
        (the prototype's own nonlinear law) has no native form.
    geometry : Geometry
        Folded into the generated code as constants.
    model_identifier : str
        Name of the FMU's binary and C identifiers' prefix.
    fmi_version : int
        2 (FMI 2.0) or 3 (FMI 3.0): the same C core behind either API, the
        same variables (FMI 3: ``Float64`` and ``String``, the same value
        references) and the same model structure.
    fold_model : bool
        Fold the model's values and the friction compensation into the laws
        (:func:`workbench.fmu.native_folded.folded_law_program`): the Python
        controller FMU's floats, bit for bit, at the price of ``theta_``
        parameters and ``friction_compensation`` that no longer change the law.
        Folded, the prototype's own friction law (``spec.friction ==
        "prototype"``, ``spec.prototype`` a loaded prototype) has a native form too.
    parametric : bool
        With ``fold_model``: the folded laws with the values of ``spec.model``'s
        columns read from its ``theta_`` parameters (``spec.model`` the template
        of :func:`workbench.fmu.native_folded.parametric_model`): the same
        floats as the folded form, one FMU for every model of the same non-zero
        columns, smoothing velocity and friction compensation; the friction
        columns are not switched by ``friction_compensation`` (folded).

    Raises
    ------
    FMUError
        When the specification has no native form.
    """
    if fmi_version not in (2, 3):
        raise FMUError(f"native controller: --fmi: 2 or 3, got {fmi_version!r}")
    if spec.friction == "prototype" and not (fold_model and spec.prototype is not None and not isinstance(spec.prototype, str)):
        raise FMUError("native controller: friction compensation 'prototype' (the prototype's own nonlinear law) "
                       "has no native form; use 'model' or 'none'")
    from workbench.fmu.controller_interface import controller_interface

    iface = controller_interface(spec, geometry)
    model = spec.model
    if model is None:
        columns, names = [], ()
    else:  # every column: friction compensation is switched at run time (friction_compensation)
        columns = [int(c) for c in model.column_indices]
        names = tuple(model.columns)
    params = iface["parameters"]
    n_model = len(params) - 13
    loop = fk_newton_loop(geometry)
    if fold_model and model is not None:
        from workbench.fmu.native_folded import folded_law_program

        prototype = spec.prototype if spec.friction == "prototype" else None
        cols = [int(c) for c in model.column_indices] if parametric else None
        laws = "\n".join(folded_law_program(geometry, variant, model, spec.friction, n_model, prototype, cols)
                         .c_source(f"law_{variant}") for variant in VARIANTS)
    else:
        laws = "\n".join(law_program(geometry, variant, columns).c_source(f"law_{variant}") for variant in VARIANTS)
    ops = regressor_program(geometry, columns).count() if columns else OperationCount(0, 0, 0)
    starts = ([iface["input_starts"][k] for k in ("q", "dq", "qd", "dqd", "ddqd") for _ in range(3)]
              + [0.0] * 3 + [p["value"] for p in params])
    friction = set() if fold_model and parametric else set(iface["friction_columns"])
    phi_home = home_rod_angle(geometry)
    head = _GENERATED_HEAD % dict(
        api_header=f"fmi{fmi_version}Functions.h",
        variant=spec.variant,
        model_name=model.name if model is not None else "none",
        n_model=n_model,
        n_variants=len(iface["variants"]),
    )
    data = _GENERATED_DATA % dict(
        geometry=", ".join(repr(p["value"]) for p in params[6:12]),
        friction_columns=", ".join(["1" if p["name"] in friction else "0" for p in params[13:]] + ["0"]),
        variant_index=list(VARIANTS).index(spec.variant) if spec.variant in VARIANTS else 0,
        friction_on=1 if spec.friction == "model" else 0,
        phi_home=phi_home,
        stroke_lo=float(geometry.stroke[0]),
        stroke_hi=float(geometry.stroke[1]),
        starts=", ".join(repr(float(v)) for v in starts),
        guid="@GUID@",
    )
    # one source file: generated head, the fixed declarations, generated constants and functions, the core, the API
    c_source = "\n".join([head, c_file("native_controller.h"), data, loop.c_source("fk"), laws, "",
                           c_file("native_controller.c"), c_file(f"native_fmi{fmi_version}.c")])
    md = native_model_description(spec, iface, starts, model_identifier, fmi_version)
    h = hashlib.sha256((c_source + "\0" + md).encode())
    guid = "{" + str(uuid.uuid5(GUID_NAMESPACE, h.hexdigest())) + "}"
    c_source, md = c_source.replace("@GUID@", guid), md.replace("@GUID@", guid)
    return NativeController(model_identifier, c_source, md, names, ops, loop.step.count())


def write_native_controller(spec, geometry: Geometry, path: str | Path, model_identifier: str = "NativeController",
                            compiler: str = "gcc", fmi_version: int = 2, fold_model: bool = False,
                            parametric: bool = False) -> Path:
    """Generate, compile and package a native controller FMU (FMI 2.0, or 3.0 with ``fmi_version=3``).

    The binary is compiled with ``compiler -O2 -shared -fPIC`` against the
    FMI headers that fmpy ships; the sources travel in the FMU (FMI 3: with
    ``sources/buildDescription.xml``).

    Raises
    ------
    FMUError
        When the compiler is missing or fails, or the path cannot be written.
    """
    import fmpy

    gen = native_controller_source(spec, geometry, model_identifier, fmi_version, fold_model, parametric)
    platform = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
    if shutil.which(compiler) is None:
        raise FMUError(f"native controller: the C compiler {compiler!r} is not on PATH")
    include = Path(fmpy.__file__).parent / "c-code"
    path = Path(path)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = tmp / "controller.c"
        src.write_text(gen.c_source)
        lib = tmp / f"{model_identifier}.so"
        run = subprocess.run([compiler, "-O2", "-shared", "-fPIC", "-std=c99", "-I", str(include), "-o", str(lib), str(src), "-lm"],
                             capture_output=True, text=True)
        if run.returncode != 0:
            raise FMUError(f"native controller: {compiler} failed: {run.stderr.strip().splitlines()[-1] if run.stderr.strip() else run.returncode}")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", gen.model_description)
                z.writestr("sources/controller.c", gen.c_source)
                if fmi_version == 3:
                    z.writestr("sources/buildDescription.xml", BUILD_DESCRIPTION % model_identifier)
                z.write(lib, f"binaries/{platform}/{model_identifier}.so")
        except OSError as exc:
            raise FMUError(f"native controller: cannot write {path}: {exc.strerror}") from None
    return path
