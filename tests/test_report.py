"""Tests of spacecoop.experiments.{paper, figures, report}: packaged paper data, figures
written without overwriting, and the Markdown report."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from spacecoop import __version__
from spacecoop.experiments.analysis.metrics import metrics_rows
from spacecoop.experiments.paper.report import MARKS, RunRecord, write_report
from spacecoop.experiments.paper.values import AXES, TABLES, paper_value, reported_errors, twin_case
from spacecoop.experiments.viz.figures import case_figures, method_label, run_figures
from spacecoop.sim.result import SimulationResult

K = 2001
DT = 1e-3
REF = {"target_position": (3,), "target_quaternion": (4,), "internal_force": (12,)}
F_ID = np.r_[20.0, np.zeros(5), -20.0, np.zeros(5)]


def fake_result(seed: int, chatter: float, *, reference: bool = True) -> SimulationResult:
    rng = np.random.default_rng(seed)
    shapes = REF if reference else {}
    r = SimulationResult.allocate(K, n=12, m=2, reference_shapes=shapes, config='case = "A"\n')
    t = np.arange(K) * DT
    r.t[:] = t
    p_d = np.c_[0.1 * np.sin(2 * t), 0.01 * t, 0.1 * np.cos(2 * t) + 0.5]
    r.target_position[:] = p_d + 1e-5 * rng.standard_normal((K, 3))
    r.target_quaternion[:, 0] = 1.0
    r.target_quaternion[:, 3] = 1e-5 * np.sin(t)
    r.internal_force[:] = F_ID + chatter * np.sign(np.sin(2 * np.pi * 100 * t))[:, None]
    r.tau[:] = np.sin(t)[:, None] + chatter * rng.choice([-1.0, 1.0], size=(K, 12))
    if reference:
        r.reference["target_position"][:] = p_d
        r.reference["target_quaternion"][:, 0] = 1.0
        r.reference["internal_force"][:] = F_ID
    return r


def rows(case: str, method: str, friction: str, factor: float) -> list[dict]:
    """Rows equal to ``factor`` times the paper's (mean negative on x), or 1e-5 if none."""
    out = []
    for stat in ("mean", "rms"):
        paper = paper_value(twin_case(case), stat, method, friction)
        v = factor * (paper if paper is not None else np.full(6, 1e-5))
        if stat == "mean":
            v = v * np.r_[-1.0, np.ones(5)]
        row = {"case": case, "stat": stat, "method": method, "friction": friction}
        out.append(row | dict(zip(AXES, map(float, v), strict=True)))
    return out


def record(case: str, method: str, friction: str, factor: float, **kw) -> RunRecord:
    name = f"{case}-{method}-{friction}"
    return RunRecord(
        name=name,
        case=case,
        method=method,
        friction=friction,
        rows=rows(case, method, friction, factor),
        wall_time_s=12.5,
        config=f'case = "{case}"\nmethod = "{method}"\n',
        case_file=f"{name}/case.toml",
        **kw,
    )


def test_packaged_paper_data() -> None:
    data = reported_errors()
    assert len(data) == 30
    assert {r["table"] for r in data} == set(TABLES)
    for r in data:
        assert TABLES[r["table"]] == (r["case"], r["stat"])
        assert all(isinstance(r[a], float) and r[a] > 0 for a in AXES)
    np.testing.assert_array_equal(
        paper_value("A", "mean", "ismc_sign", "none"),
        [1.08e-5, 3.37e-6, 4.63e-7, 3.68e-6, 1.46e-6, 1.43e-6],
    )
    assert paper_value("C5", "rms", "afismc", "stribeck")[2] == 1.59e-4
    assert paper_value("BN", "rms", "afismc", "linear") is None
    assert paper_value("B", "rms", "ismc_sat", "stribeck") is None
    assert twin_case("C3N") == "C3" and twin_case("BN") == "B" and twin_case("A") == "A"
    data[0]["x"] = -1.0  # callers get copies
    assert reported_errors()[0]["x"] == 1.08e-5
    csv_file = (
        Path(__file__).parents[1] / "src/spacecoop/experiments/paper/data/reported_errors.csv"
    )
    assert "Sensors 2024, 24, 3718" in csv_file.read_text(encoding="utf-8").splitlines()[0]


def test_method_labels() -> None:
    assert method_label("ismc_sign") == "TDE+ISMC (sign)"
    assert method_label("afismc-stribeck") == "TDE+AFISMC stribeck"
    assert method_label("other") == "other"


def test_run_figures_written_once(tmp_path: Path) -> None:
    r = fake_result(0, 0.5)
    paths = run_figures(r, tmp_path, title="A-ismc_sign-none")
    names = sorted(p.name for p in paths)
    assert names == sorted(
        f"A-ismc_sign-none_{s}.png"
        for s in ("torques", "internal_force", "internal_force_error", "pose_errors")
    )
    assert all(p.stat().st_size > 1000 and p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    before = {p: p.stat().st_mtime_ns for p in paths}
    with pytest.raises(FileExistsError):
        run_figures(r, tmp_path, title="A-ismc_sign-none")
    assert {p: p.stat().st_mtime_ns for p in paths} == before
    assert run_figures(r, tmp_path, title="A-ismc_sign-none", overwrite=True) == paths
    # no references: only what can be drawn
    bare = run_figures(fake_result(1, 0.0, reference=False), tmp_path, title="x", stem="bare")
    assert sorted(p.name for p in bare) == ["bare_internal_force.png", "bare_torques.png"]


def test_case_figures(tmp_path: Path) -> None:
    results = {
        "ismc_sign": fake_result(0, 1.0),
        "ismc_sat": fake_result(1, 0.2),
        "afismc": fake_result(2, 0.01),
        "afismc-stribeck": fake_result(3, 0.02),
        "empty": SimulationResult.allocate(0, n=12, m=2, status="failed"),
    }
    paths = case_figures(results, tmp_path / "figs", case_code="B")
    want = ["trajectory", "pose_errors", "internal_force", "internal_force_fft", "torques"]
    assert [p.name for p in paths] == [f"B_{w}.png" for w in want]
    assert all(p.is_file() and p.stat().st_size > 1000 for p in paths)
    (tmp_path / "figs" / "B_torques.png").write_bytes(b"keep")
    with pytest.raises(FileExistsError, match="B_"):
        case_figures(results, tmp_path / "figs", case_code="B")
    assert (tmp_path / "figs" / "B_torques.png").read_bytes() == b"keep"
    case_figures(results, tmp_path / "figs", case_code="B", overwrite=True)
    assert (tmp_path / "figs" / "B_torques.png").read_bytes()[:4] == b"\x89PNG"


def make_runs() -> list[RunRecord]:
    runs = [
        record("A", "ismc_sign", "none", 1.5, figures=["figs/A-ismc_sign-none_torques.png"]),
        record("A", "ismc_sat", "none", 1.5, phi=0.05),
        record("A", "afismc", "none", 0.5),
        record("B", "ismc_sign", "linear", 1.0),
        record("B", "ismc_sat", "linear", 1.0),
        record("B", "afismc", "linear", 2.0),
        record("B", "afismc", "stribeck", 1.0),
        record("C3", "ismc_sign", "linear", 1.0),
        record(
            "C3",
            "ismc_sat",
            "linear",
            1.0,
            status="diverged",
            message="loop closure 2.1 mm at t = 3.2 s",
        ),
        record("C3", "afismc", "linear", 1.0),
        RunRecord(
            name="C5-afismc-linear",
            case="C5",
            method="afismc",
            friction="linear",
            status="failed",
            message="SingularReference: J_g | singular",
        ),
        record("BN", "afismc", "linear", 8.0),
        record("BN", "ismc_sign", "linear", 4.0),
    ]
    return runs


def test_report_contents(tmp_path: Path) -> None:
    runs = make_runs()
    extra = "## Φ sweep\n\n| Φ | rms x |\n|---|---|\n| 0.05 | 1.00e-05 |\n"
    path = write_report(
        tmp_path, runs, extra_sections=[extra], case_figures={"A": ["figs/A_pose_errors.png"]}
    )
    assert path == tmp_path / "report.md"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# spacecoop")
    assert __version__ in text
    assert re.search(r"\d{4}-\d{2}-\d{2}", text)
    for table in range(4, 12):
        assert f"### Table {table}:" in text
    # every paper value, formatted with 3 significant digits
    for row in reported_errors():
        for a in AXES:
            assert f"{row[a]:.2e}" in text
    assert "1.08e-05" in text and "4.79e-06" in text
    # ours: 1.5 x paper for A sign -> 1.62e-05 and ratio 1.5; A afismc ratio 0.5
    table4 = text.split("### Table 4:")[1].split("### Table 5:")[0]
    assert "1.62e-05" in table4
    sign_ratio = [
        ln for ln in table4.splitlines() if "A-ismc_sign-none" in ln and "ours/paper" in ln
    ]
    assert sign_ratio and sign_ratio[0].endswith("| ours/paper" + " | 1.50" * 6 + " |")
    assert any("A-afismc-none" in ln and "| 0.500 |" in ln for ln in table4.splitlines())
    sign_row = [ln for ln in table4.splitlines() if "A-ismc_sign-none" in ln and "sign of" in ln]
    assert sign_row and "| - | + | + | + | + | + |" in sign_row[0]
    assert "(Φ = 5.00e-02)" in table4
    # failed / diverged runs, messages (pipes escaped)
    assert MARKS["failed"] in text and MARKS["diverged"] in text
    assert "`C5-afismc-linear` **FAILED**" in text
    assert "SingularReference: J_g \\| singular" in text
    assert "loop closure 2.1 mm at t = 3.2 s" in text
    table10 = text.split("### Table 10:")[1].split("### Table 11:")[0]
    assert "**FAILED**" in table10 and "not run" in table10
    # N cases: compared with B's tables, explained, ratio N / non-N
    assert "### Case BN vs Table 6 (case B)" in text and "### Case BN vs Table 7 (case B)" in text
    assert "nominal model" in text and "real robot" in text
    n_section = text.split("### Case BN vs our case B")[1].split("##")[0]
    assert "| afismc | linear | rms" + " | 4.00" * 6 + " |" in n_section
    assert "| ismc_sign | linear | rms" + " | 4.00" * 6 + " |" in n_section
    assert "median 4.00, range 4.00 to 4.00" in text
    # verdicts
    verdicts = text.split("## Did AFISMC beat sign and sat on RMS?")[1]
    assert (
        "- Case A (friction: none): Yes: AFISMC RMS below ismc_sign and ismc_sat on 6 of 6"
        in verdicts
    )
    assert "paper: 4 of 6 (y, z, rx, rz)" in verdicts
    assert "- Case B (friction: linear): No:" in verdicts
    assert "- Case C3 (friction: linear):" in verdicts and "ismc_sat diverged" in verdicts
    assert "- Case C5 (friction: linear): cannot be decided, AFISMC failed" in verdicts
    # figures, configurations, extra section verbatim at the end
    assert "![A_pose_errors](figs/A_pose_errors.png)" in text
    assert "![A-ismc_sign-none_torques](figs/A-ismc_sign-none_torques.png)" in text
    assert text.count("<details>") == sum(1 for r in runs if r.figures)
    assert all(f"- [`{r.name}`]({r.case_file})" in text for r in runs if r.case_file)
    # configurations are linked, not inlined (the report used to be 90% TOML)
    assert "- [`BN-afismc-linear`](BN-afismc-linear/case.toml)" in text
    assert "```toml" not in text
    assert text.rstrip("\n").endswith(extra.rstrip("\n"))
    with pytest.raises(FileExistsError):
        write_report(tmp_path, runs)
    assert path.read_text(encoding="utf-8") == text
    write_report(tmp_path, runs[:2], overwrite=True)
    assert "C5-afismc-linear" not in path.read_text(encoding="utf-8")


def test_report_from_real_metrics_and_figures(tmp_path: Path) -> None:
    results = {"ismc_sign": fake_result(0, 1.0), "afismc": fake_result(2, 0.01)}
    runs = []
    for method, r in results.items():
        figs = run_figures(r, tmp_path / "figs", title=f"A-{method}-none")
        runs.append(
            RunRecord(
                name=f"A-{method}-none",
                case="A",
                method=method,
                friction="none",
                rows=metrics_rows(r, case="A", method=method, friction="none"),
                figures=[p.relative_to(tmp_path) for p in figs],
                config=r.config,
            )
        )
    cf = case_figures(results, tmp_path / "figs", case_code="A")
    text = write_report(
        tmp_path, runs, case_figures={"A": [p.relative_to(tmp_path) for p in cf]}
    ).read_text(encoding="utf-8")
    for link in re.findall(r"!\[[^]]*\]\(([^)]+)\)", text):
        assert (tmp_path / link).is_file(), link
    assert "ismc_sat" in text and "not run" in text
