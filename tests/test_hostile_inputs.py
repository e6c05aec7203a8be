"""A corpus of hostile inputs, generated here, by category, each with the outcome class it must have.

Outcome classes (:data:`OUTCOMES`):

* ``refused``: exit 2, 1-3 lines, the file (or option) in error and the problem named,
  before anything runs;
* ``write-failed``: exit 2 after the run, one line naming the folder, the reason and
  which files are complete;
* ``ran``: exit 0 (a hostile name is a label: the run writes inside its output folder);
* ``problems``: ``workbench validate`` exit 1, naming the problem.

For every case the test asserts, through the command line's entry point: the exit status
of its class; no Python traceback (an exception escaping ``cli.main`` fails the case);
nothing written outside the case's output folder; the temporary folder's entries
unchanged; nothing left in the SSP cache by a refused input.

The cases run in-process (``workbench.cli.main``) so that the corpus stays fast (an
environment a case needs, such as a read-only or a full file system, is simulated by
patching the one system call it changes); a few representative ones also run as a real
``workbench`` process at the end. ``bench/hostile_corpus.py`` runs the corpus against any
checkout and prints the outcome class each case has there.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from cosim_testfmus import build_c_fmu, run_cli
from workbench import cli

#: Outcome class -> the exit status it has.
OUTCOMES = {"refused": 2, "write-failed": 2, "ran": 0, "problems": 1}

ROOT = Path(__file__).resolve().parents[1]
PROTO = (ROOT / "models" / "prototypes" / "prototype1.toml").read_text()
MODEL = (ROOT / "models" / "identified" / "prototype1" / "reduced.toml").read_text()
TRAJ = (ROOT / "scenarios" / "trajectories" / "demo_slow.toml").read_text()

BAD_BYTES = {
    "latin1": "name = \"caf\xe9\"\n".encode("latin-1"),
    "utf16": "stop = 1.0\n".encode("utf-16"),
    "binary": bytes(range(256)) * 4,
}


@pytest.fixture(scope="module")
def dahl(tmp_path_factory) -> Path:
    """CDahlquist.fmu, with CGain.fmu (a direct feedthrough y = g u) beside it."""
    d = tmp_path_factory.mktemp("hostile_fmus")
    build_c_fmu("CGain", d)
    return build_c_fmu("CDahlquist", d)


@dataclass(frozen=True)
class Case:
    """One hostile input: ``make(dir, fmu)`` writes the files and returns the command's arguments.

    ``patch(monkeypatch, dir)`` simulates the environment the case needs (a full or
    read-only file system) by patching the one system call it changes.
    """

    id: str
    make: Callable[[Path, Path], list[str]]
    names: str  # the file (or option) the message must name
    problem: str  # a regular expression the message must match
    output: str = "out"  # the output folder, relative to the case's folder
    outcome: str = "refused"  # a class of OUTCOMES
    patch: Callable | None = None

    @property
    def category(self) -> str:
        return self.id.split("-")[0]


def scenario(fmu: Path, extra: str = "", head: str = "") -> str:
    return f'{head}stop = 1.0\nstep = 0.1\nrecord = ["dahl.x"]\n{extra}\n[fmus.dahl]\nfmu = "{fmu}"\n'


def builtin_scenario(fmu_name: str, pname: str, target: str) -> str:
    return (f'stop = 1.0\nstep = 0.1\n[fmus.w]\nfmu = "{fmu_name}"\n'
            f'parameters = {{ {pname} = "file:{target}" }}\n')


def matrix(base: str = "s.toml", extra: str = "", axes: str = '[axes.seed]\nkey = "seed"\nvalues = [0, 1]\n') -> str:
    return f'scenario = "{base}"\n{extra}\n{axes}'


def w(d: Path, name: str, text: str | bytes) -> Path:
    p = d / name
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def run_args(f: Path, d: Path) -> list[str]:
    return ["run", str(f), "-o", str(d / "out"), "--no-build", "--no-plots", "--progress", "off"]


def batch_args(f: Path, d: Path, *more: str) -> list[str]:
    return ["batch", str(f), "-o", str(d / "out"), "--progress", "off", *more]


def _cases() -> list[Case]:
    cases: list[Case] = []

    # -- 1. not UTF-8 text, wherever a TOML is read -----------------------------------------------
    for label, raw in BAD_BYTES.items():
        cases += [
            Case(f"utf8-scenario-{label}", lambda d, f, raw=raw: run_args(w(d, "bad.toml", raw), d),
                 "bad.toml", r"not UTF-8 text"),
            Case(f"utf8-extends-{label}", lambda d, f, raw=raw: (
                w(d, "bad.toml", raw), run_args(w(d, "s.toml", scenario(f, head='extends = "bad.toml"\n')), d))[1],
                 "bad.toml", r"not UTF-8 text"),
            Case(f"utf8-matrix-{label}", lambda d, f, raw=raw: batch_args(w(d, "bad.toml", raw), d),
                 "bad.toml", r"not UTF-8 text"),
            Case(f"utf8-matrix-base-{label}", lambda d, f, raw=raw: (
                w(d, "bad.toml", raw), batch_args(w(d, "m.toml", matrix("bad.toml")), d))[1],
                 "bad.toml", r"not UTF-8 text"),
            Case(f"utf8-prototype-{label}", lambda d, f, raw=raw: (
                w(d, "bad.toml", raw), run_args(w(d, "s.toml", builtin_scenario("plant", "prototype", "bad.toml")), d))[1],
                 "bad.toml", r"prototype file.*not UTF-8 text"),
            Case(f"utf8-model-{label}", lambda d, f, raw=raw: (
                w(d, "bad.toml", raw), run_args(w(d, "s.toml", builtin_scenario("controller", "model", "bad.toml")), d))[1],
                 "bad.toml", r"model file.*not UTF-8 text"),
            Case(f"utf8-trajectory-{label}", lambda d, f, raw=raw: (
                w(d, "bad.toml", raw),
                run_args(w(d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "bad.toml")), d))[1],
                 "bad.toml", r"trajectory file.*not UTF-8 text"),
        ]
    cases.append(Case("utf8-selfcheck-prototype", lambda d, f: ["selfcheck", "-p", str(w(d, "bad.toml", b"\xff\xfe"))],
                      "bad.toml", r"not UTF-8 text"))

    # -- 2. sizes that cannot run -------------------------------------------------------------------
    cases += [
        Case("size-steps-beyond-limit", lambda d, f: run_args(w(d, "s.toml", scenario(f).replace(
            "stop = 1.0\nstep = 0.1", "stop = 1e9\nstep = 1e-6")), d), "s.toml", r"step: at most 1e\+12 communication steps"),
        Case("size-steps-infinite", lambda d, f: run_args(w(d, "s.toml", scenario(f).replace(
            "stop = 1.0\nstep = 0.1", "stop = 1e308\nstep = 1e-300")), d), "s.toml", r"communication steps"),
        Case("size-recorder-memory", lambda d, f: run_args(w(d, "s.toml", scenario(f).replace(
            "stop = 1.0\nstep = 0.1", "stop = 1e6\nstep = 1e-6")), d),
             "s.toml", r"1000000000000 steps.*GiB, more than the .* GiB allowed"),
        Case("size-matrix-millions", lambda d, f: (w(d, "s.toml", scenario(f)), batch_args(w(d, "m.toml", matrix(axes="".join(
            f'[axes.a{i}]\nkey = "{k}"\nvalues = {list(range(40))}\n'
            for i, k in enumerate(("seed", "stop", "start", "record_every"))))), d))[1],
             "m.toml", r"at most 10000 runs.*= 2560000 runs"),
        Case("size-matrix-just-over", lambda d, f: (w(d, "s.toml", scenario(f)), batch_args(w(d, "m.toml", matrix(axes=(
            f'[axes.seed]\nkey = "seed"\nvalues = {list(range(101))}\n[axes.b]\nkey = "stop"\nvalues = {list(range(1, 101))}\n'
        ))), d))[1], "m.toml", r"at most 10000 runs in a matrix, got 101 seed x 100 b = 10100 runs"),
        Case("size-scenario-file", lambda d, f: run_args(w(d, "big.toml", "# " + "x" * (5 * 2**20) + "\n"), d),
             "big.toml", r"bytes, more than the 4194304 bytes"),
        Case("size-matrix-file", lambda d, f: batch_args(w(d, "big.toml", "# " + "x" * (5 * 2**20) + "\n"), d),
             "big.toml", r"bytes, more than the 4194304 bytes"),
    ]

    # -- 3. nesting too deep ------------------------------------------------------------------------
    deep_array = "x = " + "[" * 3000 + "]" * 3000 + "\n"
    deep_table = "x = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n"
    cases += [
        Case("nest-array-scenario", lambda d, f: run_args(w(d, "s.toml", deep_array + scenario(f)), d),
             "s.toml", r"nested more than 32 levels"),
        Case("nest-table-scenario", lambda d, f: run_args(w(d, "s.toml", deep_table + scenario(f)), d),
             "s.toml", r"nested more than 32 levels"),
        Case("nest-array-matrix", lambda d, f: batch_args(w(d, "m.toml", deep_array + matrix()), d),
             "m.toml", r"nested more than 32 levels"),
        Case("nest-array-prototype", lambda d, f: ["selfcheck", "-p", str(w(d, "p.toml", deep_array + PROTO))],
             "p.toml", r"nested more than 32 levels"),
        Case("nest-array-model", lambda d, f: (w(d, "m.toml", deep_array + MODEL), run_args(
            w(d, "s.toml", builtin_scenario("controller", "model", "m.toml")), d))[1], "m.toml", r"nested more than 32"),
        Case("nest-array-33", lambda d, f: run_args(w(d, "s.toml", "x = " + "[" * 33 + "1" + "]" * 33 + "\n"
                                                      + scenario(f)), d), "s.toml", r"nested more than 32 levels"),
    ]

    def chain(d: Path, f: Path, n: int) -> Path:
        for i in range(n):
            w(d, f"c{i}.toml", f'extends = "c{i + 1}.toml"\n')
        w(d, f"c{n}.toml", scenario(f))
        return d / "c0.toml"

    cases += [
        Case("nest-extends-20", lambda d, f: run_args(chain(d, f, 20), d), "c0.toml", r"extends: a chain of at most 16"),
        Case("nest-extends-300", lambda d, f: run_args(chain(d, f, 300), d), "c0.toml", r"extends: a chain of at most 16"),
        Case("nest-extends-matrix-base", lambda d, f: batch_args(w(d, "m.toml", matrix("c0.toml")), d)
             if chain(d, f, 40) else [], "c0.toml", r"extends: a chain of at most 16"),
    ]

    # -- 4. names that become paths -------------------------------------------------------------------
    for label, text in {"nul": "a\\u0000b", "dotdot": "..", "traversal": "../../escaped", "slash": "a/b",
                        "backslash": "a\\\\b", "dot": ".", "control": "a\\tb", "long": "n" * 200}.items():
        cases.append(Case(f"name-scenario-{label}", lambda d, f, text=text: [
            "run", str(w(d, "s.toml", scenario(f, head=f'name = "{text}"\n'))), "--no-build", "--no-plots"],
            "s.toml", r"name: a name", output="runs"))
    for label, text in {"nul": "a\\u0000b", "dotdot": "..", "traversal": "../escaped", "slash": "x/y"}.items():
        cases.append(Case(f"name-matrix-{label}", lambda d, f, text=text: (
            w(d, "s.toml", scenario(f)), ["batch", str(w(d, "m.toml", f'name = "{text}"\n' + matrix())), "--progress", "off"]
        )[1], "m.toml", r"name: a name", output="runs"))

    # -- 5. unknown or misspelt keys in prototype, model and trajectory files ---------------------------
    def proto_case(label: str, text: str, problem: str) -> Case:
        return Case(f"key-prototype-{label}", lambda d, f: ["selfcheck", "-p", str(w(d, "p.toml", text))],
                    "p.toml", problem)

    cases += [
        proto_case("gravty", PROTO.replace("gravity = 9.81", "gravty = 0.0"), r"geometry.gravty: a known key"),
        proto_case("mas", PROTO.replace("mass = 1.45", "mass = 1.45\nmas = 2.0"), r"bodies.rod.mas: a known key"),
        proto_case("toplevel", "nmae = 'x'\n" + PROTO, r"nmae: a known key"),
        proto_case("friction-fcc", PROTO.replace('model = "linear"', 'model = "linear"\nFcc = [1.0, 1.0, 1.0]'),
                   r"friction.Fcc: a known key"),
        proto_case("table", PROTO + "\n[bodeis.extra]\nmass = 1.0\n", r"bodeis: a known key"),
        proto_case("negative-mass", PROTO.replace("mass = 7.46", "mass = -7.46"), r"bodies.slider.mass: expected a positive"),
        Case("key-prototype-in-scenario", lambda d, f: (
            w(d, "p.toml", PROTO.replace("gravity = 9.81", "gravty = 0.0")),
            run_args(w(d, "s.toml", builtin_scenario("plant", "prototype", "p.toml")), d))[1],
             "p.toml", r"geometry.gravty: a known key"),
    ]

    def model_case(label: str, text: str, problem: str) -> Case:
        return Case(f"model-{label}", lambda d, f: (w(d, "m.toml", text), run_args(
            w(d, "s.toml", builtin_scenario("controller", "model", "m.toml")), d))[1], "m.toml", problem)

    first_value = re.search(r"value = ([-0-9.e]+)", MODEL).group(0)
    cases += [
        model_case("unknown-top", "kindd = 'x'\n" + MODEL, r"kindd: a known key"),
        model_case("unknown-parameter-key", MODEL.replace(first_value, first_value + "\nvlaue = 1.0", 1),
                   r"parameters\.\w+\.vlaue: a known key"),
        model_case("negative-std", MODEL.replace("std = ", "std = -", 1), r"std: a standard deviation >= 0"),
        model_case("negative-mass", MODEL + '\n[parameters.mneg]\ncolumn = "m3"\ncombination = { m3 = 1.0 }\n'
                                            'value = -12.5\n', r"parameters.mneg.value: a positive mass"),
        model_case("negative-friction", MODEL + '\n[parameters.fneg]\ncolumn = "Fv1"\ncombination = { Fv1 = 1.0 }\n'
                                                'value = -3.0\n', r"parameters.fneg.value: a non-negative Fv1"),
        Case("key-trajectory", lambda d, f: (w(d, "t.toml", TRAJ.replace("nH =", "nh = 11\nnH =")), run_args(
            w(d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "t.toml")), d))[1], "t.toml",
             r"nh: a known key"),
        Case("workers-zero", lambda d, f: batch_args(w(d, "m.toml", matrix()), d, "--workers", "0"),
             "--workers", r"worker processes >= 1, got 0"),
        Case("workers-negative", lambda d, f: batch_args(w(d, "m.toml", matrix()), d, "--workers", "-3"),
             "--workers", r"worker processes >= 1, got -3"),
        Case("workers-text", lambda d, f: batch_args(w(d, "m.toml", matrix()), d, "--workers", "two"),
             "--workers", r"a whole number of worker processes"),
    ]

    # -- 6. file: references of the wrong kind; an SSP export never packs arbitrary files ----------------
    cases += [
        Case("kind-trajectory-passwd", lambda d, f: run_args(
            w(d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "/etc/passwd")), d),
             "s.toml", r"trajectory_file: a trajectory file .*/etc/passwd"),
        Case("kind-model-is-prototype", lambda d, f: (w(d, "p.toml", PROTO), run_args(
            w(d, "s.toml", builtin_scenario("controller", "model", "p.toml")), d))[1], "p.toml", r"a model file"),
        Case("kind-prototype-is-trajectory", lambda d, f: (w(d, "t.toml", TRAJ), run_args(
            w(d, "s.toml", builtin_scenario("plant", "prototype", "t.toml")), d))[1], "t.toml", r"a prototype file"),
        Case("kind-folder", lambda d, f: ((d / "folder").mkdir(), run_args(
            w(d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "folder")), d))[1], "s.toml",
             r"a regular file"),
        Case("kind-device", lambda d, f: run_args(
            w(d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "/dev/null")), d), "s.toml",
             r"a regular file"),
        Case("kind-ssp-export-passwd", lambda d, f: (d / "out").mkdir() or ["export", "ssp", str(w(d, "s.toml", builtin_scenario(
            "trajectory", "trajectory_file", "/etc/passwd"))), "-o", str(d / "out" / "x.ssp")], "s.toml",
             r"a trajectory file"),
    ]

    # -- 7. SSP archives with members beyond the limits ----------------------------------------------------
    def bomb(d: Path, size: int, name: str = "resources/a.fmu") -> Path:
        p = d / "bomb.ssp"
        with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", "<x/>")
            z.writestr(name, b"\0" * 1000)
        raw = bytearray(p.read_bytes())
        i = raw.rfind(b"PK\x01\x02")  # the last member's central directory entry: declare a huge size
        raw[i + 24:i + 28] = struct.pack("<I", size)
        p.write_bytes(bytes(raw))
        return p

    def many(d: Path) -> Path:
        p = d / "many.ssp"
        with zipfile.ZipFile(p, "w") as z:
            for i in range(20_001):
                z.writestr(f"m{i}", b"")
        return p

    def traversal(d: Path) -> Path:
        p = d / "evil.ssp"
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("SystemStructure.ssd", "<x/>")
            z.writestr("../../evil.txt", b"owned")
        return p

    cases += [
        Case("ssp-member-bomb", lambda d, f: run_args(bomb(d, 0xFFFFFFF0), d), "bomb.ssp",
             r"a member of at most 536870912 bytes"),
        Case("ssp-many-members", lambda d, f: run_args(many(d), d), "many.ssp", r"at most 20000 members"),
        Case("ssp-traversal", lambda d, f: run_args(traversal(d), d), "evil.ssp", r"members inside the archive"),
        Case("ssp-not-zip", lambda d, f: run_args(w(d, "x.ssp", b"not a zip"), d), "x.ssp", r"an SSP archive"),
    ]

    # -- 8. a file for the other command; files that are not there ---------------------------------------
    cases += [
        Case("command-matrix-to-run", lambda d, f: (w(d, "s.toml", scenario(f)), run_args(w(d, "m.toml", matrix()), d))[1],
             "m.toml", r"this is a matrix file.*workbench batch"),
        Case("command-scenario-to-batch", lambda d, f: batch_args(w(d, "s.toml", scenario(f)), d),
             "s.toml", r"this is a scenario file.*workbench run"),
        Case("command-prototype-to-run", lambda d, f: run_args(w(d, "p.toml", PROTO), d), "p.toml",
             r"this is a prototype file"),
        Case("command-model-to-run", lambda d, f: run_args(w(d, "m.toml", MODEL), d), "m.toml", r"this is a model file"),
        Case("command-fmu-to-run", lambda d, f: run_args(f, d), "CDahlquist.fmu", r"not UTF-8 text"),
        Case("missing-scenario", lambda d, f: run_args(d / "nope.toml", d), "nope.toml", r"not found"),
        Case("missing-matrix", lambda d, f: batch_args(d / "nope.toml", d), "nope.toml", r"not found"),
        Case("missing-extends", lambda d, f: run_args(w(d, "s.toml", scenario(f, head='extends = "nope.toml"\n')), d),
             "nope.toml", r"not found"),
        Case("missing-fmu", lambda d, f: run_args(w(d, "s.toml", scenario(d / "nope.fmu")), d), "nope.fmu", r"not found"),
        Case("missing-prototype", lambda d, f: ["selfcheck", "-p", str(d / "nope.toml")], "nope.toml", r"not found"),
        Case("missing-validate", lambda d, f: ["validate", str(d / "nope.fmu")], "nope.fmu", r"not found"),
        Case("missing-ssp", lambda d, f: run_args(d / "nope.ssp", d), "nope.ssp", r"not found"),
    ]
    return cases


# -- helpers of the later categories ---------------------------------------------------------------------

def fmu_variant(d: Path, f: Path, *edits: tuple[str, str], name: str = "v.fmu") -> Path:
    """A copy of FMU ``f`` whose model description has the (old, new) text replacements ``edits``."""
    out = d / name
    with zipfile.ZipFile(f) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                for old, new in edits:
                    assert old in text, old
                    text = text.replace(old, new, 1)
                data = text.encode()
            dst.writestr(info, data)
    return out


_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="{name}">
  <ssd:System name="sys">
    <ssd:Elements>
      <ssd:Component name="dahl" source="resources/CDahlquist.fmu">
        <ssd:Connectors><ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{stop}">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.1"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def ssp(d: Path, f: Path, name: str = "sys", stop: str = "1.0", archive: bool = True) -> Path:
    """An SSP of one CDahlquist component: an ``.ssp`` archive (or its folder) whose SSD has ``name``."""
    from xml.sax.saxutils import quoteattr

    ssd = _SSD.replace('name="{name}"', f"name={quoteattr(name)}").format(stop=stop)
    if not archive:
        w(d, "sys/SystemStructure.ssd", ssd)
        (d / "sys" / "resources").mkdir(exist_ok=True)
        shutil.copy(f, d / "sys" / "resources" / "CDahlquist.fmu")
        return d / "sys"
    p = d / "s.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(f, "resources/CDahlquist.fmu")
    return p


def gain_loop(d: Path, f: Path, algorithm: str) -> Path:
    """Two CGain FMUs (y = 2 u, a declared direct feedthrough) in a loop."""
    g = f.parent / "CGain.fmu"
    return w(d, "s.toml", f'stop = 1.0\nstep = 0.1\nalgorithm = "{algorithm}"\nrecord = ["a.y"]\n'
                          f'[fmus.a]\nfmu = "{g}"\nparameters = {{ g = 2.0 }}\n'
                          f'[fmus.b]\nfmu = "{g}"\nparameters = {{ g = 2.0 }}\n'
                          '[[connections]]\nfrom = "a.y"\nto = "b.u"\n[[connections]]\nfrom = "b.y"\nto = "a.u"\n')


def indefinite_model(extra: str = "") -> str:
    """Prototype 1's Model 2 with b01 = -1000: M(q), J included, is indefinite."""
    i = MODEL.index("[parameters.b01]")
    j = MODEL.index("value = ", i)
    k = MODEL.index("\n", j)
    return extra + MODEL[:j] + "value = -1000.0" + MODEL[k:]


_HOLDERS: list[subprocess.Popen] = []


def hold_lock(folder: Path) -> None:
    """Another process that holds the lock of ``folder`` (as a second workbench command would)."""
    folder.mkdir(parents=True, exist_ok=True)
    code = ("import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT); "
            "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, b'pid %d' % os.getpid()); print('held', flush=True); "
            "time.sleep(120)")
    p = subprocess.Popen([sys.executable, "-c", code, str(folder / ".workbench.lock")], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "held"
    _HOLDERS.append(p)


def dead_lock(folder: Path) -> None:
    """A lock file left by a process that died holding it (the kernel released its lock)."""
    folder.mkdir(parents=True, exist_ok=True)
    code = ("import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT); "
            "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, b'pid %d' % os.getpid()); os.kill(os.getpid(), 9)")
    subprocess.run([sys.executable, "-c", code, str(folder / ".workbench.lock")])


def read_only(under: str):
    """A patch: every file created under the case's ``under`` folder fails with EROFS (a read-only mount)."""
    def patch(mp, d: Path):
        real = os.open
        root = str(d / under)

        def fake(path, flags, *a, **k):
            if str(path).startswith(root) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
            return real(path, flags, *a, **k)
        mp.setattr(os, "open", fake)
        real_mkdir = Path.mkdir

        def mkdir(self, *a, **k):
            if str(self).startswith(root) and not self.exists():
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
            return real_mkdir(self, *a, **k)
        mp.setattr(Path, "mkdir", mkdir)
    return patch


def disk_free(n_bytes: int):
    """A patch: the file system reports ``n_bytes`` free (a nearly full disk)."""
    def patch(mp, d: Path):
        real = shutil.disk_usage
        mp.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=n_bytes))
    return patch


def full_after(n_bytes: int, name: str = "results.csv", code: int = errno.ENOSPC):
    """A patch: writes to ``name`` fail with ``code`` (ENOSPC, EIO) after ``n_bytes`` (a disk filling up mid-run)."""
    def patch(mp, d: Path):
        import io

        real_open = io.open

        def fake_open(file, mode="r", *a, **k):
            fh = real_open(file, mode, *a, **k)
            if Path(str(file)).name != name or "w" not in mode:
                return fh
            written = [0]
            real_write = fh.write

            def write(text):
                written[0] += len(text)
                if written[0] > n_bytes:
                    raise OSError(code, os.strerror(code))
                return real_write(text)
            fh.write = write
            return fh
        import builtins
        mp.setattr(builtins, "open", fake_open)
        mp.setattr(io, "open", fake_open)  # Path.write_text opens through io.open
    return patch


def _more_cases() -> list[Case]:
    cases: list[Case] = []
    S = lambda d, f, **k: w(d, "s.toml", scenario(f, **k))  # noqa: E731

    # -- 9. the output side: checked before the work ---------------------------------------------------
    cases += [
        Case("out-existing-file", lambda d, f: (w(d, "o", "x"), [*run_args(S(d, f), d)[:-6], "-o", str(d / "o"),
                                                                  "--no-build", "--no-plots", "--progress", "off"])[1],
             "/o", r"output folder: a folder, this is a file"),
        Case("out-dev-null", lambda d, f: [*run_args(S(d, f), d)[:2], "-o", "/dev/null", "--no-build", "--no-plots"],
             "/dev/null", r"a folder, this is a device"),
        Case("out-under-file", lambda d, f: (w(d, "o", "x"), [*run_args(S(d, f), d)[:2], "-o", str(d / "o" / "sub"),
                                                               "--no-build", "--no-plots"])[1],
             "/o", r"a folder that can be made, .*/o is a file"),
        Case("out-nul", lambda d, f: [*run_args(S(d, f), d)[:2], "-o", "a\0b", "--no-build", "--no-plots"],
             "a\\x00b", r"a path without NUL"),
        Case("out-read-only-run", lambda d, f: run_args(S(d, f), d), "out", r"a folder that can be made \(Read-only",
             patch=read_only("out")),
        Case("out-read-only-existing", lambda d, f: ((d / "out").mkdir(), run_args(S(d, f), d))[1], "out",
             r"a writable folder \(Read-only file system\)", patch=read_only("out")),
        Case("out-read-only-batch", lambda d, f: (S(d, f), batch_args(w(d, "m.toml", matrix()), d))[1], "out",
             r"batch folder: a folder that can be made \(Read-only", patch=read_only("out")),
        Case("out-read-only-ssp", lambda d, f: ((d / "out").mkdir(), ["export", "ssp", str(S(d, f)), "-o",
                                                                      str(d / "out" / "x.ssp")])[1],
             "out", r"a writable (folder|output file)", patch=read_only("out")),
        Case("out-read-only-controller", lambda d, f: ((d / "out").mkdir(), [
            "export", "controller", "--variant", "pd", "-o", str(d / "out" / "c.fmu")])[1],
             "out", r"a writable (folder|output file)", patch=read_only("out")),
        Case("out-ssp-is-folder", lambda d, f: ((d / "out" / "x.ssp").mkdir(parents=True), [
            "export", "ssp", str(S(d, f)), "-o", str(d / "out" / "x.ssp")])[1], "x.ssp", r"a writable output file"),
        Case("out-full-before-run", lambda d, f: run_args(S(d, f), d), "out", r"room for about .* MiB, the file "
             r"system has 0\.0977 MiB free", patch=disk_free(100 * 1024)),
        Case("out-full-before-batch", lambda d, f: (S(d, f), batch_args(w(d, "m.toml", matrix()), d))[1], "out",
             r"batch folder: room for about", patch=disk_free(1024)),
        Case("out-full-mid-write", lambda d, f: run_args(S(d, f), d), "out", r"writing results.csv failed \(No space "
             r"left on device\); complete: none; results.csv is incomplete \(the run itself ended ok with 11 rows\)",
             outcome="write-failed", patch=full_after(40)),
        Case("out-full-summary", lambda d, f: run_args(S(d, f), d), "out", r"writing summary.json failed \(No space "
             r"left on device\); complete: results.csv; summary.json is incomplete", outcome="write-failed",
             patch=full_after(10, "summary.json")),
        Case("out-eio-mid-write", lambda d, f: run_args(S(d, f), d), "out", r"writing results.csv failed "
             r"\(Input/output error\); complete: none", outcome="write-failed", patch=full_after(40, code=errno.EIO)),
        Case("out-locked", lambda d, f: (hold_lock(d / "out"), run_args(S(d, f), d))[1], "out",
             r"another workbench command is writing it \(pid \d+\); wait for it"),
        Case("out-locked-batch", lambda d, f: (S(d, f), hold_lock(d / "out"), batch_args(w(d, "m.toml", matrix()), d))[2],
             "out", r"batch folder: a folder no other command is writing"),
        Case("out-build-dev-null", lambda d, f: ["build", "-o", "/dev/null", "trajectory"], "/dev/null",
             r"FMU folder: a folder, this is a device"),
        Case("out-identify-under-file", lambda d, f: (w(d, "o", "x"), ["identify", "--prototype", "1", "-o",
                                                                        str(d / "o" / "id")])[1],
             "/o", r"identification folder: a folder that can be made, .*/o is a file"),
        Case("out-dead-lock", lambda d, f: (dead_lock(d / "out"), run_args(S(d, f), d))[1], "s", r"ok, 1 s simulated",
             outcome="ran"),
        Case("out-emoji-name", lambda d, f: [*run_args(S(d, f, head='name = "' + "\U0001F600" * 100 + '"\n'), d)[:2],
                                             "--no-build", "--no-plots"], "results", r"results: runs/run-[0-9a-f]{10}/",
             output="runs", outcome="ran"),
        Case("out-long-name", lambda d, f: [*run_args(S(d, f, head='name = "' + "n" * 100 + '"\n'), d)[:2],
                                            "--no-build", "--no-plots"], "results", r"ok", output="runs", outcome="ran"),
    ]

    # -- 10. SSP names and files: labels stay in the output folder; refused SSPs leave no cache ------------
    for label, name in {"dotdot": "../../x", "absolute": "/tmp/wb-escaped", "slash": "a/b/c", "dot": "."}.items():
        cases.append(Case(f"sspname-{label}", lambda d, f, name=name: [
            "run", str(ssp(d, f, name)), "--no-build", "--no-plots", "--progress", "off"], "results",
            r"results: runs/", output="runs", outcome="ran"))
    cases.append(Case("sspname-folder-dotdot", lambda d, f: [
        "run", str(ssp(d, f, "../../x", archive=False)), "--no-build", "--no-plots"], "results", r"results: runs/",
        output="runs", outcome="ran"))
    for label, ch in {"c1": "\x85", "zwsp": "\u200b", "ls": "\u2028", "bidi": "\u202e", "isolate": "\u2066"}.items():
        cases.append(Case(f"sspname-{label}", lambda d, f, ch=ch: run_args(ssp(d, f, f"a{ch}b"), d), "s.ssp",
                          r"name: a name without control or format characters"))
    cases += [
        Case("sspfile-stop-1e300", lambda d, f: run_args(ssp(d, f, stop="1e300"), d), "s.ssp",
             r"at most 1e\+12 communication steps"),
        Case("sspfile-fifo", lambda d, f: (os.mkfifo(d / "f.ssp"), run_args(d / "f.ssp", d))[1], "f.ssp",
             r"not a regular file"),
        Case("sspfile-char-device", lambda d, f: ((d / "z.ssp").symlink_to("/dev/zero"), run_args(d / "z.ssp", d))[1],
             "/dev/zero", r"not a regular file"),
        Case("sspfile-symlink-loop", lambda d, f: ((d / "l.ssp").symlink_to(d / "l.ssp"), run_args(d / "l.ssp", d))[1],
             "l.ssp", r"symbolic link loop"),
    ]

    # -- 11. names shown and used safely (scenario, matrix) -----------------------------------------------
    for label, ch in {"c1": "\\u0085", "zwsp-alone": "\\u200b", "ls": "\\u2028", "ps": "\\u2029",
                      "bidi": "\\u202e", "bom": "\\ufeff", "esc": "\\u001b[2J"}.items():
        cases.append(Case(f"name-scenario-{label}", lambda d, f, ch=ch: [
            "run", str(S(d, f, head=f'name = "x{ch}y"\n' if label != "zwsp-alone" else f'name = "{ch}"\n')),
            "--no-build", "--no-plots"], "s.toml", r"name: a name without control or format characters",
            output="runs"))
        cases.append(Case(f"name-matrix-{label}", lambda d, f, ch=ch: (S(d, f), [
            "batch", str(w(d, "m.toml", f'name = "x{ch}y"\n' + matrix())), "--progress", "off"])[1],
            "m.toml", r"name: a name without control or format characters", output="runs"))

    # -- 12. models that cannot be physical -----------------------------------------------------------------
    def model_run(d: Path, text: str) -> list[str]:
        w(d, "m.toml", text)
        return run_args(w(d, "s.toml", builtin_scenario("controller", "model", "m.toml")), d)

    cases += [
        Case("physical-indefinite-run", lambda d, f: model_run(d, indefinite_model()), "m.toml",
             r"mass matrix M\(q\), J included, is positive definite.*least eigenvalue -\d+.* kg at the pose z="),
        Case("physical-indefinite-batch", lambda d, f: (model_run(d, indefinite_model()), batch_args(
            w(d, "mx.toml", matrix()), d))[1], "m.toml", r"least eigenvalue -\d+"),
        Case("physical-indefinite-export", lambda d, f: (w(d, "m.toml", indefinite_model()), (d / "out").mkdir(), [
            "export", "controller", "--variant", "pdplus", "--model", str(d / "m.toml"), "-o", str(d / "out" / "c.fmu")]
        )[2], "m.toml", r"least eigenvalue -\d+.*allow_nonphysical = true"),
        Case("physical-allow-not-boolean", lambda d, f: model_run(d, indefinite_model('allow_nonphysical = "yes"\n')),
             "m.toml", r"allow_nonphysical: expected true or false"),
        Case("physical-gravity-1e308", lambda d, f: ["selfcheck", "-p", str(w(d, "p.toml", PROTO.replace(
            "gravity = 9.81", "gravity = 1e308")))], "p.toml", r"geometry.gravity: expected a number of magnitude"),
        Case("physical-mass-1e300", lambda d, f: ["selfcheck", "-p", str(w(d, "p.toml", PROTO.replace(
            "mass = 7.46", "mass = 1e300")))], "p.toml", r"bodies.slider.mass: expected a number of magnitude"),
    ]

    # -- 13. algebraic loops and matrices that do not expand --------------------------------------------------
    cases += [
        Case("loop-gauss-seidel", lambda d, f: run_args(gain_loop(d, f, "gauss-seidel"), d), "s.toml",
             r"connections: no algebraic loop under Gauss-Seidel, a\.\w+ -> .* -> a\.\w+ passes only direct"),
        Case("loop-gauss-seidel-batch", lambda d, f: (gain_loop(d, f, "gauss-seidel"), batch_args(
            w(d, "m.toml", matrix()), d))[1], "m.toml", r"no algebraic loop under Gauss-Seidel"),
        Case("matrix-exclude-all", lambda d, f: (S(d, f), batch_args(w(d, "m.toml", matrix(
            extra='[[exclude]]\nseed = ["0", "1"]\n')), d))[1], "m.toml",
             r"exclude: a selection that leaves at least one run, the \[\[exclude\]\] entries remove all 2 runs"),
        Case("matrix-two-axes-one-key", lambda d, f: (S(d, f), batch_args(w(d, "m.toml", matrix(
            axes='[axes.seed]\nkey = "seed"\nvalues = [0, 1]\n[axes.again]\nkey = "seed"\nvalues = [2, 3]\n')), d))[1],
             "m.toml", r"axes.again: keys no other axis sets, axes.seed sets seed too"),
        Case("matrix-two-axes-named", lambda d, f: (S(d, f), batch_args(w(d, "m.toml", matrix(
            axes='[axes.a]\nkey = "stop"\nvalues = [1.0, 2.0]\n[axes.b.values.x]\nstop = 3.0\nseed = 1\n')), d))[1],
             "m.toml", r"axes.b: keys no other axis sets, axes.a sets stop too"),
    ]

    # -- 14. broken FMUs: what fmpy's validation flags is refused at load --------------------------------------
    broken = {
        "duplicate-name": (('name="u"', 'name="x"'), r"variable names that are unique, 'x' appears more than once"),
        "vr-above-2-32": (('valueReference="1"', 'valueReference="4294967296"'),
                          r"a value reference in 0 \.\. 4294967295, got 4294967296"),
        "vr-negative": (('valueReference="1"', 'valueReference="-1"'), r"a value reference in 0 \.\. 4294967295, got -1"),
        "start-text": (('start="-1.0"', 'start="zero point five"'), r"a start value of its type Real, got 'zero point five'"),
        "start-empty": (('start="1.0"', 'start=""'), r"a start value of its type Real, got ''"),
    }
    for label, (edit, problem) in broken.items():
        cases.append(Case(f"fmu-{label}", lambda d, f, edit=edit: run_args(S(d, fmu_variant(d, f, edit)), d),
                          "v.fmu", problem))
        cases.append(Case(f"fmu-{label}-validate", lambda d, f, edit=edit: [
            "validate", "--no-run", str(fmu_variant(d, f, edit))], "v.fmu",
            r"fmpy: .*|refused by the workbench at load", outcome="problems"))

    # -- 15. paths the system cannot resolve, options out of range ---------------------------------------------
    def loop_link(d: Path, name: str) -> Path:
        (d / name).symlink_to(d / name)
        return d / name

    cases += [
        Case("path-symlink-loop-scenario", lambda d, f: run_args(loop_link(d, "l.toml"), d), "l.toml",
             r"without a symbolic link loop"),
        Case("path-symlink-loop-fmu", lambda d, f: run_args(S(d, loop_link(d, "l.fmu")), d), "s.toml",
             r"fmus.dahl.fmu: a file path without a symbolic link loop"),
        Case("path-symlink-loop-extends", lambda d, f: (loop_link(d, "l.toml"), run_args(
            S(d, f, head='extends = "l.toml"\n'), d))[1], "s.toml", r"extends: a scenario file path without a symbolic"),
        Case("path-symlink-loop-matrix", lambda d, f: batch_args(loop_link(d, "m.toml"), d), "m.toml",
             r"without a symbolic link loop"),
        Case("path-symlink-loop-file-param", lambda d, f: (loop_link(d, "t.toml"), run_args(w(
            d, "s.toml", builtin_scenario("trajectory", "trajectory_file", "t.toml")), d))[1], "s.toml",
             r"trajectory_file: a file path without a symbolic link loop"),
        Case("path-nul-extends", lambda d, f: run_args(S(d, f, head='extends = "a\\u0000b.toml"\n'), d), "s.toml",
             r"extends: a scenario file path without NUL"),
        Case("path-nul-file-param", lambda d, f: run_args(w(d, "s.toml", builtin_scenario(
            "trajectory", "trajectory_file", "a\\u0000b.toml")), d), "s.toml", r"trajectory_file: a file path without NUL"),
        Case("path-nul-fmu", lambda d, f: run_args(w(d, "s.toml", scenario(Path("a\\u0000b.fmu"))), d), "s.toml",
             r"fmus.dahl.fmu: a file path without NUL"),
        Case("path-nosuchuser-fmu", lambda d, f: run_args(S(d, Path("~nosuchuser/x.fmu")), d), "s.toml",
             r"~nosuchuser names no user"),
        Case("path-nosuchuser-scenario", lambda d, f: run_args(Path("~nosuchuser/s.toml"), d), "~nosuchuser",
             r"names no user"),
        Case("path-fmu-dir-is-file", lambda d, f: [*run_args(w(d, "s.toml", builtin_scenario(
            "trajectory", "trajectory_file", "t.toml")) if w(d, "t.toml", TRAJ) else None, d), "--fmu-dir", "/etc/passwd"],
             "/etc/passwd", r"--fmu-dir: a folder for the workbench's FMUs, this is a file"),
        Case("path-ssp-export-nul", lambda d, f: ["export", "ssp", str(S(d, f)), "-o", "a\0b.ssp"], "a\\x00b",
             r"path without NUL"),
        Case("path-controller-export-nul", lambda d, f: ["export", "controller", "--variant", "pd", "-o", "a\0b.fmu"],
             "a\\x00b", r"path without NUL"),
        Case("option-poses-zero", lambda d, f: ["selfcheck", "--poses", "0"], "--poses", r"from 1 to 10000000, got 0"),
        Case("option-poses-negative", lambda d, f: ["selfcheck", "--poses", "-5"], "--poses", r"got -5"),
        Case("option-poses-text", lambda d, f: ["selfcheck", "--poses", "many"], "--poses", r"a whole number of poses"),
        Case("option-seed-negative", lambda d, f: ["identify", "--prototype", "1", "--seed", "-1"], "--seed",
             r"a seed >= 0, got -1"),
        Case("option-timeout-zero", lambda d, f: [*run_args(S(d, f), d), "--timeout", "0"], "--timeout",
             r"a number of seconds > 0"),
        Case("option-timeout-nan", lambda d, f: [*run_args(S(d, f), d), "--timeout", "nan"], "--timeout",
             r"a number of seconds > 0"),
    ]

    # -- 16. TOML that would not finish parsing --------------------------------------------------------------
    dots = ".".join(["a"] * 200_000)
    cases += [
        Case("hang-dotted-header", lambda d, f: run_args(w(d, "s.toml", scenario(f) + f"[{dots}]\nx = 1\n"), d),
             "s.toml", r"keys of more than 32 dotted parts"),
        Case("hang-dotted-key", lambda d, f: run_args(w(d, "s.toml", f"{dots} = 1\n" + scenario(f)), d), "s.toml",
             r"keys of more than 32 dotted parts"),
        Case("hang-dotted-matrix", lambda d, f: batch_args(w(d, "m.toml", f"[{dots}]\n" + matrix()), d), "m.toml",
             r"keys of more than 32 dotted parts"),
        Case("hang-dotted-33", lambda d, f: run_args(w(d, "s.toml", scenario(f) + "[" + ".".join("a" * 33) + "]\n"), d),
             "s.toml", r"keys of more than 32 dotted parts"),
    ]
    return cases


CASES = _cases() + _more_cases()


def _snapshot(root: Path, skip: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if here == skip or skip in here.parents:
            dirnames[:] = []
            continue
        for n in filenames + [dn for dn in dirnames if (here / dn) == skip]:
            p = here / n
            if p == skip:
                continue
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
        dirnames[:] = [dn for dn in dirnames if here / dn != skip]
    return out


def test_corpus_size():
    assert len(CASES) >= 150, len(CASES)
    assert len({c.id for c in CASES}) == len(CASES)
    assert {c.outcome for c in CASES} <= set(OUTCOMES)


@pytest.fixture
def _no_lock_holders():
    yield
    while _HOLDERS:
        p = _HOLDERS.pop()
        p.kill()
        p.wait()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_refused_cleanly(case: Case, dahl, tmp_path, monkeypatch, capsys, _no_lock_holders):
    root = tmp_path / "case"
    work = root / "work"
    work.mkdir(parents=True)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    cache = tmp_path / "cache"
    args = case.make(work, dahl)
    out_dir = work / case.output
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("WORKBENCH_CACHE", str(cache))
    before = _snapshot(root, out_dir)
    capsys.readouterr()
    with monkeypatch.context() as mp:
        if case.patch is not None:
            case.patch(mp, work)
        try:
            rc = cli.main(args)
        except SystemExit as exc:  # argparse's usage errors
            rc = exc.code
    text = "\n".join(x for x in capsys.readouterr() if x).strip()
    lines = text.splitlines()
    assert rc == OUTCOMES[case.outcome], f"{case.outcome} expected: {text}"
    assert "Traceback" not in text
    assert 1 <= len(lines) <= (3 if case.outcome in ("refused", "write-failed") else 12), text
    assert case.names in text, text
    assert re.search(case.problem, text), text
    assert _snapshot(root, out_dir) == before, "files written outside the output folder"
    assert sorted(os.listdir(tmp)) == [], "entries left in the temporary folder"
    assert not (tmp_path / "escaped").exists() and not (root / "escaped").exists()
    assert not Path("/tmp/wb-escaped").exists() and not (root / "x").exists()
    if case.outcome == "refused":
        left = sorted(p.name for p in (cache / "ssp").iterdir()) if (cache / "ssp").is_dir() else []
        assert left == [], "a refused input left its extraction in the SSP cache"


@pytest.mark.parametrize("case_id", ["utf8-scenario-latin1", "name-scenario-traversal", "command-matrix-to-run",
                                     "workers-zero"])
def test_hostile_input_real_process(case_id, dahl, tmp_path):
    case = next(c for c in CASES if c.id == case_id)
    work = tmp_path / "work"
    work.mkdir()
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    args = case.make(work, dahl)
    env_tmp = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = str(tmp)
    try:
        p = run_cli(*args, cwd=work)
    finally:
        if env_tmp is None:
            os.environ.pop("TMPDIR")
        else:
            os.environ["TMPDIR"] = env_tmp
    text = (p.stdout + p.stderr).strip()
    assert p.returncode != 0 and "Traceback" not in text and len(text.splitlines()) <= 3, text
    assert case.names in text and re.search(case.problem, text), text
    assert not (work / "runs").exists() or not any((work / "runs").iterdir())
    assert os.listdir(tmp) == []
    shutil.rmtree(work)
