"""Gain tuning under uncertainty: ``spacecoop tune`` (:mod:`.spec` the tuning files,
:mod:`.run` Optuna's ask/tell on Dask, :mod:`.report` the report)."""

from .spec import Tuning, load_tuning, tuning_names

__all__ = ["Tuning", "load_tuning", "tuning_names"]
