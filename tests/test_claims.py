"""Every number the docs state as measured is held by a test (issue 22, items 2 and 4).

How it works (also docs/testing.md): ``docs/claims.toml`` lists the claims, each a piece of
text with ``{}`` slots, the values written into them and where the value is held:

* ``held = "study:<name>"``: computed here from the shipped rows,
  ``docs/studies/<name>/runs.parquet`` (no simulation), by :data:`STUDY_CLAIMS`;
* ``held = "test:<file>"``: that test file measures it and calls ``_claims.held(id, x)``,
  which fails when the measurement is more than 3x off the stated value.

:func:`test_every_claim_appears_in_the_docs` checks that each claim's text, with the table's
values formatted as the table says, appears in README.md or a docs/**/*.md page (whitespace
runs count as one space, so a re-wrapped or moved paragraph keeps its claims). A number
changed in the markdown alone, or in the table alone, fails; so does a measurement or a
study's rows that no longer give it. ``python tests/test_claims.py --fix`` writes the table's
values into the markdown where a claim's text is found with other numbers in its slots.

The shipped studies' reports (``docs/studies/*/study.md``, every median, quantile and paired
share they quote) are checked by rebuilding them from ``runs.parquet``
(:func:`test_study_reports_rebuild_from_the_shipped_rows`).
"""

from __future__ import annotations

import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _claims import ROOT, claims, normalise, pages, render

STUDIES = ROOT / "docs" / "studies"


def _runs(name: str) -> Any:
    from spacecoop.experiments.studies.report import Runs

    return Runs(STUDIES / name)


def _q(x: np.ndarray, q: float) -> float:
    return float(np.quantile(x, q))


def _robustness(cid: str) -> list[Any]:
    r = _runs("robustness")
    pos = {m: r.values(m, "rms_position") for m in r.methods}
    att = {m: r.values(m, "rms_attitude") for m in r.methods}
    f = {m: r.values(m, "rms_force") for m in r.methods}
    allpos = np.concatenate(list(pos.values()))
    if cid == "robustness_position_median":
        medians = [np.median(v) for v in pos.values()]
        assert max(medians) / min(medians) - 1 <= 0.005  # "the same ... to within 0.5 %"
        return [float(np.median(allpos))]
    if cid == "robustness_position_quantiles":
        return [_q(allpos, 0.05), _q(allpos, 0.95)]
    if cid == "robustness_attitude_median":
        return [float(np.median(np.concatenate(list(att.values()))))]
    if cid == "robustness_force":
        return [
            v for m in ("ismc_sat", "afismc", "ismc_sign")
            for v in (float(np.median(f[m])), _q(f[m], 0.95))
        ]  # fmt: skip
    if cid == "robustness_paired":
        sat, af, sign = f["ismc_sat"], f["afismc"], f["ismc_sign"]
        assert np.all(sat < af) and np.all(sat < sign) and r.ok().all()
        return [sat.size, float(np.median(sat / af)), float(np.median(sat / sign))]
    raise KeyError(cid)


def _delay(cid: str) -> list[Any]:
    r = _runs("delay")
    steps = r.column("controller.delay_steps")
    plan = r.column("reference.plan_on").astype(str)

    def pos(m: str, on: str = "plant") -> dict[int, float]:
        mk = r.mask(m)
        v = r.values(m, "rms_position")
        return {int(d): float(x) for d, x, p in zip(steps[mk], v, plan[mk], strict=True) if p == on}

    if cid == "delay_runs":
        return [int(r.ok().sum()), int((r.ok() & (steps >= 12)).sum())]
    af, sat = pos("afismc"), pos("ismc_sat")
    if cid == "delay_afismc":
        return [af[1], af[8], af[32]]
    if cid == "delay_sat":
        ratio = [af[d] / sat[d] for d in af]
        return [min(ratio), max(ratio), min(sat.values()), max(sat.values())]
    if cid == "delay_sign":
        sign = pos("ismc_sign")
        mk = r.mask("ismc_sign")
        force = r.values("ismc_sign", "rms_force")[plan[mk] == "plant"]
        return [[min(sign.values()), max(sign.values())], [force.min(), force.max()]]
    if cid == "delay_nominal":
        nominal = np.concatenate([list(pos(m, "controller").values()) for m in r.methods])
        assert nominal.max() / nominal.min() < 1.05
        return [float(np.median(nominal))]
    raise KeyError(cid)


def _boundary(cid: str) -> list[Any]:
    r = _runs("boundary_layer")
    width = r.column("width")

    def at(metric: str, law: str, ws: tuple[float, ...]) -> list[float]:
        out = []
        for m in (f"A-{law}", f"B-{law}"):
            mk = r.mask(m)
            v = r.values(m, metric)
            out += [float(x) for w, x in zip(width[mk], v, strict=True) if float(w) in ws]
        return [min(out), max(out)]

    if cid == "boundary_sat":
        return [
            at("rms_position", "ismc_sat", (0.01, 0.02)),
            at("rms_position", "ismc_sat", (0.2,)),
        ]
    if cid == "boundary_chatter":
        return [
            at("rms_position", "ismc_sat", (0.005,)),
            at("rms_position", "ismc_sat", (0.002,)),
            at("rms_force", "ismc_sat", (0.002, 0.005)),
        ]
    every = tuple(float(w) for w in np.unique(width))
    if cid == "boundary_afismc":
        return [at("rms_position", "afismc", every), at("rms_force", "afismc", every)]
    if cid == "boundary_default":
        ratios = []
        for case in "AB":
            sat = r.values(f"{case}-ismc_sat", "rms_position")[
                r.column("width")[r.mask(f"{case}-ismc_sat")] == 0.05
            ]
            af = r.values(f"{case}-afismc", "rms_position")[
                r.column("width")[r.mask(f"{case}-afismc")] == 0.02
            ]
            ratios.append(float(af[0] / sat[0]))
        return [min(ratios), max(ratios)]
    raise KeyError(cid)


#: How each study claim is computed from the shipped rows.
STUDY_CLAIMS: dict[str, Callable[[str], list[Any]]] = {
    "robustness": _robustness,
    "delay": _delay,
    "boundary_layer": _boundary,
}


def test_every_claim_appears_in_the_docs() -> None:
    texts = pages()
    assert any(p.name == "README.md" for p in texts)
    missing = [
        cid for cid in claims() if not any(normalise(render(cid)) in t for t in texts.values())
    ]
    assert not missing, [f"{cid}: {render(cid)!r}" for cid in missing]


@pytest.mark.parametrize("cid", [c for c, v in claims().items() if v["held"].startswith("study:")])
def test_study_claims_match_the_shipped_rows(cid: str) -> None:
    study = claims()[cid]["held"].removeprefix("study:")
    computed = STUDY_CLAIMS[study](cid)
    assert render(cid, computed) == render(cid), (cid, computed)


def test_test_claims_are_read_by_their_test() -> None:
    for cid, c in claims().items():
        kind, _, where = c["held"].partition(":")
        assert kind in ("study", "test"), (cid, c["held"])
        if kind == "test":
            text = (ROOT / "tests" / where).read_text(encoding="utf-8")
            assert f'held("{cid}"' in text or f'held_text("{cid}"' in text, (
                f"{cid}: {where} does not hold it"
            )


@pytest.mark.parametrize("name", sorted(p.name for p in STUDIES.iterdir() if p.is_dir()))
def test_study_reports_rebuild_from_the_shipped_rows(name: str, tmp_path: Path) -> None:
    """``study-report`` on the shipped rows writes the shipped ``study.md`` (every number of
    it: medians, 5 and 95 % quantiles, paired shares and ratios, Wilcoxon p, run counts)."""
    from spacecoop.experiments.studies.report import write_study_report

    src = STUDIES / name
    folder = tmp_path / name
    folder.mkdir()
    shutil.copy(src / "study.toml", folder / "study.toml")
    shutil.copytree(src / "runs.parquet", folder / "runs.parquet")
    if (src / "cases").is_dir():
        shutil.copytree(src / "cases", folder / "cases")
    report = write_study_report(folder)
    assert report.read_text(encoding="utf-8") == (src / "study.md").read_text(encoding="utf-8")


def _fix() -> None:
    """Write the table's values into the markdown where a claim's text stands with other
    numbers in its slots (only the numbers change: the text keeps its line breaks)."""
    from _claims import fmt_one

    for cid, c in claims().items():
        vals = list(c["value"])
        specs = c["fmt"] if isinstance(c["fmt"], list) else [c["fmt"]] * len(vals)
        want = [fmt_one(v, f) for v, f in zip(vals, specs, strict=True)]
        parts = [re.escape(normalise(p)).replace(r"\ ", r"\s+") for p in c["text"].split("{}")]
        pattern = re.compile(r"([-+0-9.ex]+)".join(parts))
        for path in [p for pat in ("README.md", "docs/**/*.md") for p in sorted(ROOT.glob(pat))]:
            text = path.read_text(encoding="utf-8")
            out, last = [], 0
            for match in pattern.finditer(text):
                for k, number in enumerate(want, start=1):
                    out += [text[last : match.start(k)], number]
                    last = match.end(k)
            new = "".join(out) + text[last:]
            if new != text:
                path.write_text(new, encoding="utf-8")
                print(f"{path.relative_to(ROOT)}: {cid} -> {render(cid)!r}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--fix"]:
        raise SystemExit("usage: python tests/test_claims.py --fix")
    _fix()
