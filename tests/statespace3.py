"""An FMI 3.0 co-simulation test FMU with array variables (``statespace3.c``), built at test time.

``x' = A x + B u``, ``y = C x + D u`` with array input ``u`` (m), state ``x`` (n), output ``y`` (r),
matrix parameters ``A``, ``B``, ``C``, ``D``, start state ``x0`` and the sizes as structural parameters
``m``, ``n``, ``r`` that the arrays' ``Dimension`` elements refer to (see the C file for the rest).
:func:`build_statespace_fmu` writes the source FMU (the C file, a ``statespace3_config.h`` with the sizes
and start values, the model description that matches them) and compiles it with ``fmpy compile``.
"""

from __future__ import annotations

import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import numpy as np

from cosim_testfmus import fmi_stubs

__all__ = ["build_statespace_fmu"]

_SOURCE = Path(__file__).with_name("statespace3.c")


def _c_list(a: np.ndarray) -> str:
    return "{" + ", ".join(repr(float(v)) for v in np.ravel(a)) + "}"


def _xml_list(a: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(a))


def _dims(*vrs: int) -> str:
    return "".join(f'<Dimension valueReference="{vr}"/>' for vr in vrs)


def build_statespace_fmu(out_dir: Path, name: str, A, B, C, D, x0, u0=None) -> Path:
    """Write and compile a ``StateSpace3`` FMU of these matrices as ``out_dir / f"{name}.fmu"``.

    ``name`` is also the model identifier (one per build: two of them load side by side in one process).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(a, float)) for a in (A, B, C, D))
    x0 = np.asarray(x0, float)
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    assert A.shape == (n, n) and B.shape == (n, m) and C.shape == (r, n) and D.shape == (r, m) and x0.shape == (n,)
    u0 = np.zeros(m) if u0 is None else np.asarray(u0, float)
    config = "\n".join([f"#define SS_M {m}", f"#define SS_N {n}", f"#define SS_R {r}",
                        f"#define SS_A {_c_list(A)}", f"#define SS_B {_c_list(B)}", f"#define SS_C {_c_list(C)}",
                        f"#define SS_D {_c_list(D)}", f"#define SS_X0 {_c_list(x0)}", f"#define SS_U0 {_c_list(u0)}",
                        ""])
    source = _SOURCE.read_text().replace("/*FMI3_UNUSED*/\n", fmi_stubs(3))
    md = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{name}"
  instantiationToken="{{{uuid.uuid5(uuid.NAMESPACE_URL, name + config)}}}" generationTool="workbench tests"
  variableNamingConvention="structured">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="m" valueReference="1" causality="structuralParameter" variability="fixed" start="{m}"/>
    <UInt64 name="n" valueReference="2" causality="structuralParameter" variability="fixed" start="{n}"/>
    <UInt64 name="r" valueReference="3" causality="structuralParameter" variability="fixed" start="{r}"/>
    <Float64 name="A" valueReference="4" causality="parameter" variability="tunable" start="{_xml_list(A)}">{_dims(2, 2)}</Float64>
    <Float64 name="B" valueReference="5" causality="parameter" variability="tunable" start="{_xml_list(B)}">{_dims(2, 1)}</Float64>
    <Float64 name="C" valueReference="6" causality="parameter" variability="tunable" start="{_xml_list(C)}">{_dims(3, 2)}</Float64>
    <Float64 name="D" valueReference="7" causality="parameter" variability="tunable" start="{_xml_list(D)}">{_dims(3, 1)}</Float64>
    <Float64 name="x0" valueReference="8" causality="parameter" variability="fixed" start="{_xml_list(x0)}">{_dims(2)}</Float64>
    <Float64 name="u" valueReference="9" causality="input" variability="continuous" start="{_xml_list(u0)}">{_dims(1)}</Float64>
    <Float64 name="y" valueReference="10" causality="output" variability="continuous" initial="calculated">{_dims(3)}</Float64>
    <Float64 name="x" valueReference="11" causality="local" variability="continuous" initial="calculated">{_dims(2)}</Float64>
    <Float64 name="k" valueReference="12" causality="parameter" variability="fixed" start="1.0"/>
    <Float64 name="y_sum" valueReference="13" causality="output" variability="continuous" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="10"/>
    <Output valueReference="13"/>
    <InitialUnknown valueReference="10"/>
    <InitialUnknown valueReference="11"/>
    <InitialUnknown valueReference="13"/>
  </ModelStructure>
</fmiModelDescription>
'''
    build = f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{name}">
    <SourceFileSet language="C99">
      <SourceFile name="statespace3.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
'''
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", md)
        z.writestr("sources/buildDescription.xml", build)
        z.writestr("sources/statespace3.c", source)
        z.writestr("sources/statespace3_config.h", config)
    fmpy = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy), "compile", str(fmu)], capture_output=True, text=True, cwd=out_dir)
    if p.returncode != 0:
        raise RuntimeError(f"fmpy compile {fmu.name} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return fmu
