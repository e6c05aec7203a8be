"""Batch studies: matrices of scenarios run in parallel (local processes or Dask), and their generic report.

The command is :mod:`workbench.cli.batch`; the paper's study on top of a batch is :mod:`workbench.study`.
"""

__all__: list[str] = []
