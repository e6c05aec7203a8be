"""A corpus of hostile inputs, generated here: each must be refused cleanly before anything runs.

For every case the test asserts, through the command line's entry point:

* a non-zero exit status;
* at most 3 lines of output, no Python traceback (an exception escaping ``cli.main``
  fails the case);
* the file in error and the problem named in the message;
* nothing written outside the case's output folder, and the temporary folder's
  entries unchanged.

The cases run in-process (``workbench.cli.main``) so that the corpus stays fast; a few
representative ones also run as a real ``workbench`` process at the end.
"""

from __future__ import annotations

import os
import re
import shutil
import struct
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from cosim_testfmus import build_c_fmu, run_cli
from workbench import cli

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
    return build_c_fmu("CDahlquist", tmp_path_factory.mktemp("hostile_fmus"))


@dataclass(frozen=True)
class Case:
    """One hostile input: ``make(dir, fmu)`` writes the files and returns the command's arguments."""

    id: str
    make: Callable[[Path, Path], list[str]]
    names: str  # the file (or option) the message must name
    problem: str  # a regular expression the message must match
    output: str = "out"  # the output folder, relative to the case's folder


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


CASES = _cases()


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
    assert len(CASES) >= 60, len(CASES)
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_refused_cleanly(case: Case, dahl, tmp_path, monkeypatch, capsys):
    root = tmp_path / "case"
    work = root / "work"
    work.mkdir(parents=True)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    args = case.make(work, dahl)
    out_dir = work / case.output
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("WORKBENCH_CACHE", str(tmp_path / "cache"))
    before = _snapshot(root, out_dir)
    capsys.readouterr()
    try:
        rc = cli.main(args)
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    text = "\n".join(x for x in capsys.readouterr() if x).strip()
    lines = text.splitlines()
    assert rc not in (0, None), text
    assert "Traceback" not in text
    assert 1 <= len(lines) <= 3, text
    assert case.names in text, text
    assert re.search(case.problem, text), text
    assert _snapshot(root, out_dir) == before, "files written outside the output folder"
    assert sorted(os.listdir(tmp)) == [], "entries left in the temporary folder"
    assert not (tmp_path / "escaped").exists() and not (root / "escaped").exists()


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
