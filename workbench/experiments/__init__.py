"""Identification experiments: runs on the virtual prototype or the rig, their measurement, the pipeline, the report.

:mod:`.runs` tracks an excitation trajectory through the co-simulation engine
(or the plant directly) and records it; :mod:`.measurement` is the drives'
measurement chain and the filtering; :mod:`.data` runs the identification
trajectories and writes and reads their records; :mod:`.pipeline` turns the
records into Model 1 and Model 2 with the mathematics of
:mod:`workbench.identification`;
:mod:`.report` writes the identification's report; :mod:`.job` is one
prototype identified end to end (``workbench identify``, ``workbench.identify``).
Nothing heavy is imported here.
"""

__all__: list[str] = []
