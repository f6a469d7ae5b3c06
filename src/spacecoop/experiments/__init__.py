"""Experiments of Section 4 of Li et al., Sensors 2024, one sub-package per job: case files
(:mod:`.cases`), one run into a folder (:mod:`.run`), the paper's reproduction and report
(:mod:`.paper`), measures of a run (:mod:`.analysis`), studies (:mod:`.studies`) and
pictures (:mod:`.viz`); :mod:`.parallel` runs jobs on a process pool or Dask."""
