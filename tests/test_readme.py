"""The README's examples run as written."""

import re
from pathlib import Path

import matplotlib

REPO = Path(__file__).resolve().parents[1]


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_library_example_runs(monkeypatch, capsys):
    """The README's ``python`` block exactly as written, run from the repository's folder."""
    matplotlib.use("Agg")
    blocks = _python_blocks((REPO / "README.md").read_text())
    assert len(blocks) == 1
    code = blocks[0]
    assert len(code.strip().splitlines()) <= 10
    monkeypatch.chdir(REPO)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("pdplus-prototype3 2.0 ")
    status, rms = out[1].split()
    assert status == "ok"
    # the paper's PD+ with the true model tracks its trajectory within a tenth of a millimetre
    assert 0.0 < float(rms) < 0.1
    assert list(scope["table"].columns) == list(scope["run"].names)
    assert [line.get_label() for line in scope["ax"].get_lines()] == ["traj.qd1", "plant.q1"]
