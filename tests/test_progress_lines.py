"""Progress a log can show: off a terminal, plain lines at each finished run and at least every N seconds."""

from __future__ import annotations

import io
import re
import time

import pytest

from workbench.batch.execute import LOG_EVERY_S, ProgressLines


def test_lines_at_each_run_and_between(monkeypatch):
    out = io.StringIO()
    p = ProgressLines(4, "batch demo", every=0.05, stream=out)
    time.sleep(0.18)  # no run finished: the heartbeat still writes (about three lines)
    p.advance(failed=False)
    p.advance(failed=True)
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "batch demo: 4 runs to do"
    beats = [ln for ln in lines if "0/4 runs" in ln]
    assert len(beats) >= 2 and all("estimate after the first run" in ln for ln in beats)
    assert re.fullmatch(r"batch demo: 1/4 runs, 0 failed, elapsed 0m00s, about 0m0\ds left", lines[-3])
    assert re.fullmatch(r"batch demo: 2/4 runs, 1 failed, elapsed 0m00s, about 0m0\ds left", lines[-2])
    assert lines[-1].startswith("batch demo: 2/4 runs, 1 failed") and lines[-1].endswith("(done)")


def test_the_default_interval_is_at_most_30_s():
    assert LOG_EVERY_S <= 30.0


@pytest.mark.parametrize("mode, tty, lines", [("auto", False, True), ("auto", True, False), ("off", False, False)])
def test_batch_progress_mode(monkeypatch, mode, tty, lines):
    """``auto`` off a terminal writes lines; on a terminal the bar; ``off`` nothing."""
    import sys

    from workbench.batch import execute

    err = io.StringIO()
    err.isatty = lambda: tty  # type: ignore[method-assign]
    monkeypatch.setattr(sys, "stderr", err)
    bar = execute._Progress(mode, 3, "batch m")
    bar.close()
    assert ("batch m: 3 runs to do" in err.getvalue()) is lines
