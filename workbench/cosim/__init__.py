"""Co-simulation engine: scenarios, their FMU files, the master and its algorithms, SSP, results on disk.

Above the FMI import layer (:mod:`workbench.fmi`) and the workbench's own FMUs
(:mod:`workbench.fmu`, whose builder :mod:`workbench.cosim.prepare` calls):

* :mod:`~workbench.cosim.scenario_types` (what a scenario is), :mod:`~workbench.cosim.scenario_file` (TOML
  files), :mod:`~workbench.cosim.ssp_import` and :mod:`~workbench.cosim.ssp_export` (SSP 1.0);
* :mod:`~workbench.cosim.check` (a scenario against its FMUs' model descriptions),
  :mod:`~workbench.cosim.prepare` (the workbench's FMUs resolved to built files);
* :mod:`~workbench.cosim.plan` (the signal vector and each FMU's bound calls),
  :mod:`~workbench.cosim.steps` (one step function per algorithm), :mod:`~workbench.cosim.native_sweep` (the
  same steps in C, for FMUs on the raw real path), :mod:`~workbench.cosim.master`
  (the :class:`~workbench.cosim.master.System` that runs them), :mod:`~workbench.cosim.isolate` (the
  same in a child process), :mod:`~workbench.cosim.run_result` (the run's result);
* :mod:`~workbench.cosim.execution` (``run_scenario``, ``run_file``: a scenario end to end), :mod:`~workbench.cosim.result_files`
  (results on disk).

Nothing heavy is imported here; import the submodules where needed.
"""

__all__: list[str] = []
