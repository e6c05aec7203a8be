"""Small independent test FMUs for the co-simulation tests, built at test time.

Two families, so that the engine is tested against FMUs it did not build:

* pythonfmu slaves (``PyDahlquist``, ``PyGain``, ``PyFail``), built with pythonfmu's ``FmuBuilder``;
* C source FMUs (``CDahlquist``, ``CGain``), written here against fmpy's FMI 2 headers and
  compiled with ``fmpy compile`` (cmake + gcc).

Models:

* Dahlquist: ``dx/dt = k x + u`` with output ``x``, parameters ``k``, ``x0``; each step is
  integrated exactly for an input held constant over the step (zero-order hold):
  ``x(t+h) = e^{kh} x(t) + (e^{kh} - 1)/k u``.
* Gain: ``y = g u``, direct feedthrough (``y`` follows ``u`` as soon as it is set).
* Fail: output ``y = t``; ``doStep`` returns discard from ``t >= t_fail`` with the log
  message ``"PyFail: failure injected at t=..."``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import uuid
import zipfile
from pathlib import Path

__all__ = ["build_test_fmus", "run_cli", "write"]

PY_DAHLQUIST = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class PyDahlquist(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 1.0
        self.u = 0.0
        self.k = -1.0
        self.x0 = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, t, h):
        a = math.exp(self.k * h)
        b = (a - 1.0) / self.k if self.k != 0.0 else h
        self.x = a * self.x + b * self.u
        return True
'''

PY_GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial


class PyGain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.g = 1.0
        self.count = 0
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact, getter=lambda: self.g * self.u))
        self.register_variable(Real("g", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("count", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))

    def do_step(self, t, h):
        return True
'''

PY_FAIL = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status


class PyFail(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.t_fail = 0.5
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("t_fail", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def do_step(self, t, h):
        if t >= self.t_fail - 1e-12:
            self.log(f"PyFail: failure injected at t={t:g}", Fmi2Status.error)
            return False
        self.y = t + h
        return True
'''

def fmi_stubs(version: int) -> str:
    """The FMI ``version`` (2 or 3) functions the C test FMUs do not use: a section of ``tests/fmi_stubs.c``."""
    text = Path(__file__).with_name("fmi_stubs.c").read_text()
    head, _, three = text.partition("/* -- FMI 3 -- */\n")
    return head.partition("/* -- FMI 2 -- */\n")[2] if version == 2 else three


C_TEMPLATE = r'''
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

#define NR %(nr)d

typedef struct {
    double r[NR];
    double time;
    const fmi2CallbackFunctions *cb;
} Model;

static void model_start(Model *m) { %(start)s }
static void model_init(Model *m) { %(init)s }
static void model_calc(Model *m) { %(calc)s }
static void model_step(Model *m, double h) { %(step)s }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->cb = cb;
    model_start(m);
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    ((Model *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { model_init((Model *)c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { model_start((Model *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Model *m = (Model *)c;
    model_calc(m);
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NR) return fmi2Error; v[i] = m->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Model *m = (Model *)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NR) return fmi2Error; m->r[vr[i]] = v[i]; }
    return fmi2OK;
}
#define NONE(T, N) \
fmi2Status fmi2Get##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) { return n ? fmi2Error : fmi2OK; } \
fmi2Status fmi2Set##N(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { return n ? fmi2Error : fmi2OK; }
NONE(fmi2Integer, Integer)
NONE(fmi2Boolean, Boolean)
NONE(fmi2String, String)

/*FMI2_UNUSED*/
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    Model *m = (Model *)c;
    model_step(m, h);
    m->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s == fmi2LastSuccessfulTime) { *v = ((Model *)c)->time; return fmi2OK; }
    return fmi2Error;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }
'''

C_TEMPLATE = C_TEMPLATE.replace("/*FMI2_UNUSED*/\n", fmi_stubs(2))

C_MODELS = {
    # r[0] = x (output), r[1] = u (input), r[2] = k, r[3] = x0
    "CDahlquist": dict(
        nr=4,
        start="m->r[0] = 1.0; m->r[1] = 0.0; m->r[2] = -1.0; m->r[3] = 1.0;",
        init="m->r[0] = m->r[3];",
        calc="",
        step="double a = exp(m->r[2] * h); double b = m->r[2] != 0.0 ? (a - 1.0) / m->r[2] : h;"
             " m->r[0] = a * m->r[0] + b * m->r[1];",
        variables=[("x", "output", "continuous", "calculated", None), ("u", "input", "continuous", None, 0.0),
                   ("k", "parameter", "fixed", "exact", -1.0), ("x0", "parameter", "fixed", "exact", 1.0)],
        outputs=[(1, "")], initial=[(1, "4")],
    ),
    # r[0] = u (input), r[1] = y (output) = g u, r[2] = g
    "CGain": dict(
        nr=3,
        start="m->r[0] = 0.0; m->r[1] = 0.0; m->r[2] = 1.0;",
        init="m->r[1] = m->r[2] * m->r[0];",
        calc="m->r[1] = m->r[2] * m->r[0];",
        step="m->r[1] = m->r[2] * m->r[0];",
        variables=[("u", "input", "continuous", None, 0.0), ("y", "output", "continuous", "calculated", None),
                   ("g", "parameter", "fixed", "exact", 1.0)],
        outputs=[(2, "1 3")], initial=[(2, "1 3")],
    ),
}


def write(path: Path, text: str) -> Path:
    """Write ``text`` (dedented) to ``path`` and return the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text).lstrip())
    return path


def _model_description(name: str, spec: dict) -> str:
    rows = []
    for i, (vname, caus, var, init, start) in enumerate(spec["variables"]):
        attrs = f'name="{vname}" valueReference="{i}" causality="{caus}" variability="{var}"'
        if init:
            attrs += f' initial="{init}"'
        real = f'<Real start="{start!r}"/>' if start is not None else "<Real/>"
        rows.append(f"    <ScalarVariable {attrs}>{real}</ScalarVariable>")
    outs = "".join(f'<Unknown index="{i}" dependencies="{d}"/>' for i, d in spec["outputs"])
    inits = "".join(f'<Unknown index="{i}" dependencies="{d}"/>' for i, d in spec["initial"])
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{{uuid.uuid5(uuid.NAMESPACE_URL, name)}}}"
  generationTool="workbench tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true">
    <SourceFiles><File name="model.c"/></SourceFiles>
  </CoSimulation>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>{outs}</Outputs>
    <InitialUnknowns>{inits}</InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
'''


def build_c_fmu(name: str, out_dir: Path) -> Path:
    """Write a C source FMU and compile its binary with ``fmpy compile``."""
    spec = C_MODELS[name]
    fmu = out_dir / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _model_description(name, spec))
        z.writestr("sources/model.c", C_TEMPLATE % {k: spec[k] for k in ("nr", "start", "init", "calc", "step")})
    fmpy = Path(sys.executable).with_name("fmpy")
    subprocess.run([str(fmpy), "compile", str(fmu)], check=True, capture_output=True, cwd=out_dir)
    return fmu


def build_py_fmu(name: str, source: str, out_dir: Path) -> Path:
    """Build a pythonfmu FMU from the slave source ``source`` (class ``name``)."""
    from pythonfmu import FmuBuilder

    script = write(out_dir / "src" / f"{name}.py", source)
    return Path(FmuBuilder.build_FMU(script, dest=out_dir / f"{name}.fmu"))


_CACHE: dict[str, dict[str, Path]] = {}


def build_test_fmus(out_dir: Path) -> dict[str, Path]:
    """Build (once per process) every test FMU into ``out_dir``; return name -> path."""
    key = "fmus"
    if key not in _CACHE:
        out_dir.mkdir(parents=True, exist_ok=True)
        fmus = {
            "PyDahlquist": build_py_fmu("PyDahlquist", PY_DAHLQUIST, out_dir),
            "PyGain": build_py_fmu("PyGain", PY_GAIN, out_dir),
            "PyFail": build_py_fmu("PyFail", PY_FAIL, out_dir),
        }
        for name in C_MODELS:
            fmus[name] = build_c_fmu(name, out_dir)
        _CACHE[key] = fmus
    return _CACHE[key]


_CLI = (
    "import importlib.util, sys\n"
    "import workbench.cli as cli\n"
    # Subcommand modules of other engineers may not exist yet in the shared tree; the
    # real entry point (cli.main, with its error handling) runs with those that do.
    "cli.COMMAND_MODULES = [m for m in cli.COMMAND_MODULES if importlib.util.find_spec(m) is not None]\n"
    "sys.exit(cli.main(sys.argv[1:]))\n"
)


def run_cli(*args: str, fmu_dir: Path | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``workbench ARGS`` in a subprocess; return the completed process (text output)."""
    env = dict(os.environ)
    if fmu_dir is not None:
        env["WORKBENCH_FMU_DIR"] = str(fmu_dir)
    return subprocess.run([sys.executable, "-c", _CLI, *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=120)


#: The FMI 2 functions the C test FMUs do not use (FMU state, derivatives: errors); the fault FMUs and the
#: validate FMUs take them from here too.
FMI2_UNUSED = fmi_stubs(2)
