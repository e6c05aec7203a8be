"""The hostile corpus (tests/test_hostile_inputs.py) run against a checkout: the outcome class of every case.

    python bench/hostile_corpus.py                      # this checkout
    python bench/hostile_corpus.py --tree /tmp/before   # another tree's ``workbench`` package (put first on the path)
    python bench/hostile_corpus.py --compare A.json B.json

Each case runs in-process through ``workbench.cli.main`` as the test does, with a
wall-clock limit (SIGALRM, 30 s) standing for "hangs". The class it gets:

* ``refused`` / ``write-failed`` / ``ran`` / ``problems``: the corpus's own classes
  (exit 2, 2 after the run, 0, validate's 1), with at most 3 lines and no traceback for
  the first two;
* ``traceback``: an exception escaped the command line;
* ``hang``: no answer within the limit;
* ``wrote outside``: it wrote outside the case's output folder (an SSD's name as a path);
* ``accepted``: exit 0 where the case expects another class;
* ``other``: any other exit status or output.

``--json FILE`` writes the classes; ``--compare`` prints them per category, before and
after. Nothing is timed: this prints classes, not speed.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang


def classify(case, rc, text: str, escaped: bool) -> str:
    if escaped:
        return "traceback"
    if "Traceback" in text:
        return "traceback"
    lines = [x for x in text.splitlines() if x.strip()]
    expected = {"refused": 2, "write-failed": 2, "ran": 0, "problems": 1}[case.outcome]
    if rc == expected and (case.outcome not in ("refused", "write-failed") or 1 <= len(lines) <= 3):
        return case.outcome
    if rc == 0:
        return "accepted"
    return "other"


def run_all(limit: float) -> dict[str, dict]:
    import io
    from contextlib import redirect_stderr, redirect_stdout

    import pytest

    sys.path.insert(0, str(ROOT / "tests"))
    import test_hostile_inputs as corpus
    from cosim_testfmus import build_c_fmu
    from workbench import cli

    base = Path(tempfile.mkdtemp(prefix="wb_corpus_"))
    fmus = base / "fmus"
    fmus.mkdir()
    build_c_fmu("CGain", fmus)
    dahl = build_c_fmu("CDahlquist", fmus)
    signal.signal(signal.SIGALRM, _alarm)
    out: dict[str, dict] = {}
    home = os.getcwd()
    for k, case in enumerate(corpus.CASES):
        work = base / f"c{k}" / "case" / "work"  # the case's files; its temporary folder and cache beside "case"
        work.mkdir(parents=True)
        tmp = base / f"c{k}" / "tmp"
        tmp.mkdir()
        mp = pytest.MonkeyPatch()
        buf = io.StringIO()
        before = {}
        escaped = False
        rc = None
        try:
            args = case.make(work, dahl)
            os.chdir(work)
            mp.setattr(tempfile, "tempdir", str(tmp))
            mp.setenv("WORKBENCH_CACHE", str(base / f"c{k}" / "cache"))
            before = corpus._snapshot(work.parent, work / case.output)
            if case.patch is not None:
                case.patch(mp, work)
            signal.setitimer(signal.ITIMER_REAL, limit)
            with redirect_stdout(buf), redirect_stderr(buf):
                try:
                    rc = cli.main(args)
                except SystemExit as exc:
                    rc = exc.code
        except _Hang:
            out[case.id] = {"category": case.category, "class": "hang", "expected": case.outcome}
            continue
        except BaseException as exc:  # noqa: BLE001 - what escaped is the finding
            escaped = True
            buf.write(f"{type(exc).__name__}: {exc}")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            mp.undo()
            os.chdir(home)
            while corpus._HOLDERS:
                p = corpus._HOLDERS.pop()
                p.kill()
                p.wait()
        text = buf.getvalue()
        outside = corpus._snapshot(work.parent, work / case.output) != before or Path("/tmp/wb-escaped").exists()
        if Path("/tmp/wb-escaped").exists():
            import shutil

            shutil.rmtree("/tmp/wb-escaped", ignore_errors=True)
        klass = "wrote outside" if outside and not escaped else classify(case, rc, text, escaped)
        out[case.id] = {"category": case.category, "class": klass,
                        "expected": case.outcome, "first_line": (text.strip().splitlines() or [""])[0][:300]}
    return out


def compare(before: dict, after: dict) -> None:
    cats: dict[str, list[str]] = defaultdict(list)
    for cid, row in after.items():
        cats[row["category"]].append(cid)
    print(f"{'category':10s} {'cases':>5s}  before -> after")
    tb, ta = Counter(), Counter()
    for cat in sorted(cats, key=lambda c: -len(cats[c])):
        ids = cats[cat]
        b = Counter(before.get(i, {}).get("class", "absent") for i in ids)
        a = Counter(after[i]["class"] for i in ids)
        tb.update(b)
        ta.update(a)
        fmt = lambda c: ", ".join(f"{n} {k}" for k, n in c.most_common())  # noqa: E731
        print(f"{cat:10s} {len(ids):5d}  {fmt(b)}  ->  {fmt(a)}")
    print(f"{'all':10s} {len(after):5d}  {', '.join(f'{n} {k}' for k, n in tb.most_common())}  ->  "
          f"{', '.join(f'{n} {k}' for k, n in ta.most_common())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", help="a folder holding the workbench package to run instead of this checkout's")
    ap.add_argument("--json", help="write the classes here")
    ap.add_argument("--limit", type=float, default=30.0, help="seconds before a case counts as a hang")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    a = ap.parse_args()
    if a.compare:
        compare(json.loads(Path(a.compare[0]).read_text()), json.loads(Path(a.compare[1]).read_text()))
        return
    if a.tree:
        sys.path.insert(0, str(Path(a.tree).resolve()))
    rows = run_all(a.limit)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    print(Counter(r["class"] for r in rows.values()))


if __name__ == "__main__":
    main()
