"""The registered paper runs keep the metrics they had before the compiled-core refactor.

``tests/data/metrics_main.csv`` holds the Eq. 51 rows (mean and RMS of the target pose error)
of the 27 registered runs and of the 4-run Phi sweep, computed on main before the core was
reorganised (commit named in the file's header), in a process that compiled every kernel
afresh; ``metrics_main_warm.csv`` the same commit run again with numba's cache warm.

Main does not reproduce itself bit for bit: the two files agree in no value. The hot kernels
are compiled with ``fastmath={"contract"}`` (FMA fusion), and which multiply-adds fuse
depends on whether a callee is compiled into its caller's LLVM module (fresh compile,
inlined) or linked in from the cache; the difference is round-off, amplified by the closed
loop. So the comparison is to a tolerance relative to each axis' RMS error, set from main's
own spread between the two files (:data:`MAIN_SPREAD`, checked below): 1.4e-9 at most for
every run except the two chattering boundary layers of the Phi sweep. The refactor changed
no arithmetic; on identical compile states it reproduces main bit for bit (checked by hand:
fresh against fresh and warm against warm give identical trajectories).

The machine code numba makes depends on the host CPU (it compiles for it: vector widths and
instruction selection), so the stored values are per CPU type: ``metrics_main.<cpu>.csv``
and ``metrics_main_warm.<cpu>.csv`` for the LLVM name of the host CPU (``znver3``: AMD EPYC,
made on commit cf78139, the code before the control-law declarations) when present, else
the files without a CPU name (commit 71c9df1, on the CPU type the project ran on before).
The same code on another CPU type differs by up to 4e-8 of an axis' RMS error (cf78139 on
znver3 against the files without a name), beyond the tolerance. Where the host CPU has its
own files (fresh and warm rows there agree exactly), the runs must reproduce them bit for bit
(:data:`PER_CPU`); the tolerance is the fallback on other CPU types.

Regenerate (only when a change of results is intended and explained)::

    python tests/test_registered_metrics.py --write <commit>
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import llvmlite.binding
import pytest
from _helpers import paper_run, registered_cases

from spacecoop.experiments.analysis.metrics import AXES


def _for_cpu(stem: str) -> Path:
    """``tests/data/<stem>.<host cpu>.csv`` if it exists, else ``<stem>.csv``."""
    folder = Path(__file__).parent / "data"
    own = folder / f"{stem}.{llvmlite.binding.get_host_cpu_name()}.csv"
    return own if own.is_file() else folder / f"{stem}.csv"


DATA = _for_cpu("metrics_main")
WARM = _for_cpu("metrics_main_warm")
#: Allowed |change| / RMS of the axis, per run: main's own spread between a fresh compile and
#: a warm cache (largest over the axes, measured from the two files) is 1.4e-9 for
#: B-ismc_sat-linear, at most 1e-9 for every other run except the Phi sweep's chattering
#: boundary layers (sat with Phi = 0.005: 1.5e-7; Phi = 0.01: 2.4e-3, where the switching
#: amplifies round-off).
TOLERANCE = 5e-9
MAIN_SPREAD = {"A-ismc_sat-none-phi0.005": 1e-6, "A-ismc_sat-none-phi0.01": 1e-2}


def _cases():
    return registered_cases()


def run_metrics(case) -> list[dict[str, object]]:
    """The two Eq. 51 rows of one case, as the runner computes them (no files written)."""
    return paper_run(case)[2]


def _stored(path: Path = DATA) -> dict[tuple[str, str], dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        lines = [line for line in fh if not line.startswith("#")]
    return {(r["name"], r["stat"]): r for r in csv.DictReader(lines)}


def _drift(rows: dict, ref: dict, name: str) -> float:
    """Largest |change| / RMS over the axes and both stats of run ``name``."""
    worst = 0.0
    for stat in ("mean", "rms"):
        for axis in AXES:
            scale = abs(float(ref[(name, "rms")][axis]))
            got, want = float(rows[(name, stat)][axis]), float(ref[(name, stat)][axis])
            worst = max(worst, abs(got - want) / scale)
    return worst


def test_stored_metrics_cover_every_registered_run() -> None:
    names = {name for name, _ in _stored()}
    assert names == {case.name for case in _cases()} == {name for name, _ in _stored(WARM)}


def tolerance(name: str, fresh: Path = DATA, warm: Path = WARM) -> float:
    """The bound of run ``name``: :data:`MAIN_SPREAD`'s where the stored files show main
    differing from itself (fresh against warm), else :data:`TOLERANCE`."""
    if name in MAIN_SPREAD and _drift(_stored(warm), _stored(fresh), name) > 0:
        return MAIN_SPREAD[name]
    return TOLERANCE


#: Per-CPU files in use (this host's CPU type has its own rows): there fresh and warm rows
#: agree exactly (checked below), and the runs must give them bit for bit (README,
#: "Validation and speed"). Elsewhere the files without a CPU name are compared to
#: :func:`tolerance`: another CPU type's machine code differs by round-off.
PER_CPU = DATA.name != "metrics_main.csv"


@pytest.mark.parametrize(
    "pair",
    [("metrics_main.csv", "metrics_main_warm.csv"), (DATA.name, WARM.name)],
    ids=["generic", "this-cpu"],
)
def test_tolerance_covers_mains_own_spread(pair: tuple[str, str]) -> None:
    """The tolerances are no tighter than main's difference to itself (fresh compile against
    warm cache), and no looser than 10x it where that spread is above round-off (measured
    on the generic files: 6.7x for Phi = 0.005, 1.5e-7 against 1e-6, and 4.2x for
    Phi = 0.01, 2.4e-3 against 1e-2). Checked on both file pairs, so that the generic
    pair's check runs on a machine with its own pair too."""
    fresh, warm = (DATA.parent / f for f in pair)
    for name in {name for name, _ in _stored(fresh)}:
        spread = _drift(_stored(warm), _stored(fresh), name)
        tol = tolerance(name, fresh, warm)
        assert spread <= tol, (name, spread, tol)
        if tol > TOLERANCE:
            assert spread > tol / 10, (name, spread, tol)


def test_per_cpu_rows_agree_fresh_and_warm() -> None:
    """Where this CPU type has its own rows, fresh and warm agree exactly (the premise of
    the bit-for-bit check below); else there is nothing to hold."""
    if PER_CPU:
        assert _stored(DATA) == _stored(WARM)


@pytest.mark.slow
@pytest.mark.parametrize("case", _cases(), ids=lambda c: c.name)
def test_registered_run_reproduces_main(case, paper_runs) -> None:
    """Bit for bit where this CPU type has its own rows (:data:`PER_CPU`; on znver3 main
    reproduces every registered run exactly), else within :func:`tolerance`."""
    # each run simulated once for the session (conftest.paper_runs), as run_metrics does
    stored = _stored()
    rows = {(case.name, str(row["stat"])): row for row in paper_runs[case.name][2]}
    drift = _drift(rows, stored, case.name)
    exact = all(
        float(rows[k][axis]) == float(stored[k][axis])  # type: ignore[arg-type]
        for k in rows
        for axis in AXES
    )
    print(f"\n{case.name}: largest change / RMS {drift:.2e}{' (bit for bit)' if exact else ''}")
    assert set(rows) == {(case.name, "mean"), (case.name, "rms")}
    if PER_CPU:
        assert exact, (case.name, DATA.name, drift)
    assert drift <= tolerance(case.name), (case.name, drift)


def _write(commit: str) -> None:
    DATA.parent.mkdir(exist_ok=True)
    cols = ["name", "case", "stat", "method", "friction", *AXES]
    with DATA.open("w", encoding="utf-8", newline="") as fh:
        fh.write(f"# Eq. 51 metrics of the registered runs and the Phi sweep on commit {commit}\n")
        fh.write("# made by: python tests/test_registered_metrics.py --write <commit>\n")
        fh.write("# floats written with repr (exact); see tests/test_registered_metrics.py\n")
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for case in _cases():
            for row in run_metrics(case):
                w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--write":
        raise SystemExit("usage: python tests/test_registered_metrics.py --write <commit>")
    _write(sys.argv[2])
