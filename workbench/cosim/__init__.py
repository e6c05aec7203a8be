"""Co-simulation engine: scenario files, the FMI layer, the master algorithm and results on disk.

Nothing heavy is imported here; import the submodules (``workbench.cosim.scenario``,
``workbench.cosim.master``, ...) where needed.
"""

__all__: list[str] = []
