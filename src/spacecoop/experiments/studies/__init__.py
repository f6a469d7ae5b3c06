"""Studies: grids and Monte Carlo sets of runs over case keys, on Dask.

:mod:`.spec` loads a study file (registered ones in ``registered/``), :mod:`.schema` checks
it, :mod:`.samples` draws the plant of a Monte Carlo run, :mod:`.run` executes a study,
:mod:`.store` keeps its rows (``runs.parquet``), :mod:`.report` writes ``study.md``.
"""
