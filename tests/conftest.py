"""Shared fixtures: the paper's prototypes and random poses across the workspace."""

import os

import numpy as np
import pytest

from workbench.robot import load_prototype

# as the command line does (workbench --native-kernels on, its default): the tests run the workbench
# with native kernels, explicitly; tests of the switch itself set it their way
os.environ.setdefault("WORKBENCH_NATIVE", "1")


@pytest.fixture(scope="session")
def proto1():
    return load_prototype(1)


@pytest.fixture(scope="session")
def proto3():
    return load_prototype(3)


def random_task_poses(n: int, seed: int = 0):
    """Random (z, roll, pitch) inside the workspace of the paper's geometry.

    z within +-0.15 m of the level height, tilts within +-0.25 rad: every such
    pose keeps the sliders inside the stroke [0, 0.5] m.
    """
    rng = np.random.default_rng(seed)
    z = 0.9169 + rng.uniform(-0.15, 0.15, n)
    roll = rng.uniform(-0.25, 0.25, n)
    pitch = rng.uniform(-0.25, 0.25, n)
    return z, roll, pitch


def pytest_configure(config):
    """The test process ends without the C libraries' finalisers, with the session's exit status.

    The tests load pythonfmu FMUs into this process; pythonfmu 0.7's binary
    reads memory it already freed when the process's C libraries are
    finalised, and the process then aborts after its last test ("corrupted
    double-linked list", exit status 134: seen about one run in four of the
    FMU tests). The simulation workers end the same way
    (:func:`workbench.experiments.worker.end_without_finalizers`). Registered
    here, first, the handler runs after every exit handler registered later
    (pools, temporary folders, the modules the tests import); it flushes the
    standard streams and the log handlers, then ends with the status pytest
    returns (``session.exitstatus``, as the hooks left it).
    """
    import atexit
    import logging
    import sys

    def end() -> None:
        session = getattr(config, "_workbench_session", None)
        if session is None:  # pytest ended before a session: let it exit its own way
            return
        status = int(session.exitstatus)
        logging.shutdown()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)

    atexit.register(end)


def pytest_sessionstart(session):
    session.config._workbench_session = session


def pytest_sessionfinish(session, exitstatus):
    """With ``WORKBENCH_NO_SKIPS=1`` (as ``.ci/run`` sets it) a skipped test fails the session.

    Every dependency of the suite is required, so a skip means a broken install
    or an environment the suite does not expect; CI must not read that as green.
    """
    if os.environ.get("WORKBENCH_NO_SKIPS") != "1" or exitstatus != 0:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter is not None else []
    if skipped:
        reporter.ensure_newline()
        reporter.write_line(f"WORKBENCH_NO_SKIPS=1: {len(skipped)} test(s) skipped, which fails this run:", red=True)
        for rep in skipped:
            reporter.write_line(f"  {rep.nodeid}: {rep.longrepr[-1] if isinstance(rep.longrepr, tuple) else rep.longrepr}")
        session.exitstatus = 1


@pytest.fixture(autouse=True)
def _exported_ssp_validates(monkeypatch):
    """Every SSP archive a test exports (in this process) validates against the SSP 1.0 schema."""
    import sys

    from ssp_schema import assert_valid_ssp
    from workbench.cosim import ssp_export

    real = ssp_export.export_ssp

    def checked(*args, **kwargs):
        out = real(*args, **kwargs)
        assert_valid_ssp(out)
        return out

    for mod in list(sys.modules.values()):
        if getattr(mod, "export_ssp", None) is real:
            monkeypatch.setattr(mod, "export_ssp", checked)
