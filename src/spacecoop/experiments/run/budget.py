"""The memory and disk a run needs, checked before anything is planned.

A run's ``result.h5`` grows by a fixed number of doubles per sample (its datasets, the
controller logs, the reference signals); its memory does not, apart from the time vector
(the samples stream to the file, the reference is planned window by window). Both bounds
are upper estimates from the sample count and the system's size, so that a run that cannot
finish is refused with the numbers instead of failing after minutes.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..cases import Case

__all__ = ["check_budget"]


#: Doubles per sample (per joint, per arm, fixed) of a run's ``result.h5``: the fixed
#: datasets, controller logs of up to 10 values per joint and 12 per arm (e_f and, in a
#: target-frame run, the internal-force reference it used) and the reference signals.
_FILE_DOUBLES = (3 + 10 + 2, 12 + 6 + 12, 1 + 13 + 13 + 6 + 1 + 7)
#: ... and of its memory: the samples stream to the file (one block in memory), the
#: reference is planned window by window, metrics are read back in chunks and figures from
#: at most ``viz.figures.FIGURE_SAMPLES`` samples; only the run's time vector (one double
#: per sample, handed to the controller) grows with the duration.
_MEMORY_DOUBLES = (0, 0, 1)


def _per_sample(doubles: tuple[int, int, int], n: int, m: int) -> int:
    return 8 * (doubles[0] * n + doubles[1] * m + doubles[2])


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_budget(
    case: Case,
    duration: float | None,
    out_dir: str | os.PathLike[str],
    *,
    runs: int = 1,
    parallel: int = 1,
) -> None:
    """Refuse a run whose result file would not fit on the disk of ``out_dir``, or whose
    arrays would not fit in the available memory, before anything is planned.

    The estimates are upper bounds from the sample count and the system's size (the file
    is compressed, so it is usually smaller); the error gives them with what is free.
    ``runs`` such runs need ``runs`` times the disk, ``parallel`` of them at once that many
    times the memory.
    """
    dt = case.run["control_period_s"]
    d = case.run["duration_s"] if duration is None else duration
    K = int(round(d / dt))
    n, m = case.plant_system.n_joints, case.plant_system.n_arms
    stored = -(-K // case.run["record_every"])
    file_bytes = stored * _per_sample(_FILE_DOUBLES, n, m) * runs
    probe = Path(out_dir)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if file_bytes > free:
        raise ValueError(
            f"duration {d:g} s ({K} samples at {dt:g} s) needs up to {_size(file_bytes)} for "
            f"result.h5{'' if runs == 1 else f' of {runs} runs'} but {probe} has "
            f"{_size(free)} free; shorten the run (--duration) or free space"
        )
    mem = K * _per_sample(_MEMORY_DOUBLES, n, m) * parallel
    avail = _available_memory()
    if avail is not None and mem > avail:
        raise ValueError(
            f"duration {d:g} s ({K} samples at {dt:g} s) needs about {_size(mem)} of memory"
            f"{'' if parallel == 1 else f' for {parallel} runs at once'} but {_size(avail)} is "
            "available; shorten the run (--duration)"
        )


def _size(nbytes: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if nbytes < 1000 or unit == "TB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1000
    return f"{nbytes:.3g} PB"  # pragma: no cover
