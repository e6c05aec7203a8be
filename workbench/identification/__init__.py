"""Identification of the 3-PRS's relevant dynamic parameters (issue 5).

Excitation trajectories (:mod:`.excitation`), experiments on the virtual
prototype (:mod:`.experiment`), base parameters (:mod:`.base`), weighted least
squares (:mod:`.wls`), reduction to a physically feasible set (:mod:`.reduction`)
and the report (:mod:`.report`); :mod:`.pipeline` ties them together and
:mod:`.command` is the ``workbench identify`` subcommand. Nothing heavy is
imported here.
"""

__all__: list[str] = []
