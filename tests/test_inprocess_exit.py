"""A pythonfmu FMU freed by the workbench in this process leaves nothing that touches freed memory at exit.

pythonfmu 0.7's runtime resets its process-wide ``std::shared_ptr<PyState>`` in a library destructor
function; for the library that stays loaded until exit (the first pythonfmu binary a process loads)
that ran after the C++ exit handlers had destroyed the shared_ptr, writing to its freed control block,
and about one in-process script in forty aborted at exit ("corrupted double-linked list"). The
workbench now resets it when it frees an instance (:func:`workbench.fmi.instance.release_pythonfmu_state`).

Whether the freed block's reuse aborts a given process is chance; valgrind sees the access every time,
so the test runs a fresh interpreter that loads, instantiates and frees one pythonfmu FMU under valgrind
and looks for ``finalizePythonInterpreter`` among its errors (there is one without the reset, none with
it). ``bench/inprocess_exit.py`` counts the exits of 200 runs of the README example in-process.
"""

from __future__ import annotations

import os
import subprocess
import sys

from cosim_testfmus import PY_GAIN, build_py_fmu

SCRIPT = """
import sys
from workbench.fmi.instance import open_instance
from workbench.fmi.model_description import read_model

for k in range(2):  # twice: the second instance makes a new state, which its free resets again
    inst = open_instance(read_model(sys.argv[1]), f"gain{k}")
    inst.load()
    inst.instantiate()
    inst.free()
print("freed")
"""


def test_no_access_to_freed_memory_at_exit_after_an_in_process_pythonfmu_instance(tmp_path):
    fmu = build_py_fmu("PyGain", PY_GAIN, tmp_path)
    (tmp_path / "free.py").write_text(SCRIPT)
    log = tmp_path / "valgrind.txt"
    env = dict(os.environ, PYTHONMALLOC="malloc")  # Python's own allocator hides nothing from valgrind
    r = subprocess.run(["valgrind", "--error-limit=no", "--num-callers=8", f"--log-file={log}", sys.executable,
                        str(tmp_path / "free.py"), str(fmu)], capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0 and "freed" in r.stdout, r.stderr[-2000:]
    text = log.read_text()
    assert "ERROR SUMMARY" in text  # valgrind ran to the process's end, exit handlers included
    assert "finalizePythonInterpreter" not in text, text[text.index("finalizePythonInterpreter") - 1500:][:3000]
