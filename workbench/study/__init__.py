"""The paper's study: identification per seed, the matrix of runs, the verdict and its report.

Modules: :mod:`.identified` (the seed identifications), :mod:`.verdict` (the
rule, fixed before the data), :mod:`.run` (:func:`~.run.run_study`),
:mod:`.report` (``index.html``); the command is :mod:`workbench.cli.study`.
Nothing heavy is imported here.
"""

__all__: list[str] = []
