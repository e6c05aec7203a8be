"""Batch studies: matrices of scenarios run in parallel (local processes or Dask), and their reports."""

__all__: list[str] = []
