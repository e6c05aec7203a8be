"""The mathematics of identifying the 3-PRS's relevant dynamic parameters: numpy, scipy and cvxpy on the robot model.

Excitation trajectories (:mod:`.excitation`), base parameters (:mod:`.base`),
the simplification step (:mod:`.simplification`), weighted least squares
(:mod:`.wls`) and reduction to a physically feasible set (:mod:`.reduction`).
Nothing here runs a simulation: the experiments that produce the data, the
pipeline and the report are :mod:`workbench.experiments`. Nothing heavy is
imported here.
"""

__all__: list[str] = []
