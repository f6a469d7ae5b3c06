"""The registered paper runs keep the metrics they had before the compiled-core refactor.

``tests/data/metrics_main.csv`` holds the Eq. 51 rows (mean and RMS of the target pose error)
of the 27 registered runs and of the 4-run Phi sweep, computed on main before the core was
reorganised (commit named in the file's header). The refactor changes how the kernels are
organised, not what they compute, so every value must come back bit for bit; a deliberate
reordering of arithmetic would be listed in :data:`DRIFT` with its measured size.

Regenerate (only when a change of results is intended and explained)::

    python tests/test_registered_metrics.py --write <commit>
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest

from spacecoop.experiments.cases import case_names, load_case
from spacecoop.experiments.metrics import AXES, metrics_rows
from spacecoop.experiments.reproduce import PHI_BASE, phi_variants
from spacecoop.experiments.runner import with_reference
from spacecoop.sim.loop import SimulationDiverged, simulate

DATA = Path(__file__).parent / "data" / "metrics_main.csv"
#: Relative drift allowed per run name for a deliberate reordering of arithmetic; empty:
#: every registered run reproduces main bit for bit.
DRIFT: dict[str, float] = {}


def _cases():
    cases = [load_case(name) for name in case_names()]
    return cases + phi_variants(load_case(PHI_BASE))


def run_metrics(case) -> list[dict[str, object]]:
    """The two Eq. 51 rows of one case, as the runner computes them (no files written)."""
    plant, controller, reference, _, kwargs = case.build()
    try:
        result = simulate(plant, controller, **kwargs)
    except SimulationDiverged as exc:
        result = exc.result
    result = with_reference(result, reference, case.f_Id)
    rows = metrics_rows(result, case=case.code, method=case.method, friction=case.friction)
    return [{"name": case.name, **row} for row in rows]


def _stored() -> dict[tuple[str, str], dict[str, str]]:
    with DATA.open(encoding="utf-8") as fh:
        lines = [line for line in fh if not line.startswith("#")]
    return {(r["name"], r["stat"]): r for r in csv.DictReader(lines)}


def test_stored_metrics_cover_every_registered_run() -> None:
    names = {name for name, _ in _stored()}
    assert names == {case.name for case in _cases()}


@pytest.mark.slow
@pytest.mark.parametrize("case", _cases(), ids=lambda c: c.name)
def test_registered_run_reproduces_main(case) -> None:
    stored = _stored()
    tol = DRIFT.get(case.name, 0.0)
    for row in run_metrics(case):
        ref = stored[(case.name, row["stat"])]
        for axis in AXES:
            want = float(ref[axis])
            got = float(row[axis])  # type: ignore[arg-type]
            if tol == 0.0:
                assert got == want, f"{case.name} {row['stat']} {axis}: {got!r} != {want!r}"
            else:
                assert abs(got - want) <= tol * abs(want), (case.name, row["stat"], axis)


def _write(commit: str) -> None:
    DATA.parent.mkdir(exist_ok=True)
    cols = ["name", "case", "stat", "method", "friction", *AXES]
    with DATA.open("w", encoding="utf-8", newline="") as fh:
        fh.write(f"# Eq. 51 metrics of the registered runs and the Phi sweep on commit {commit}\n")
        fh.write("# made by: python tests/test_registered_metrics.py --write <commit>\n")
        fh.write("# floats written with repr (exact); compared bit for bit by the test\n")
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for case in _cases():
            for row in run_metrics(case):
                w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--write":
        raise SystemExit("usage: python tests/test_registered_metrics.py --write <commit>")
    _write(sys.argv[2])
