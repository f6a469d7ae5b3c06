"""Measures of a run: :mod:`.metrics` (Eq. 51, FFT), :mod:`.windows` (long horizons, per
10-s window)."""
