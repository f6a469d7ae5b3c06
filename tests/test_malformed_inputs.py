"""Malformed input files, generated (issue 22, item 3): the command line either works on
them or exits 2 with one line naming the file and a key; never a traceback, a crash signal
or a partial run folder.

Hypothesis mutates valid files of each kind in :data:`TARGETS` (a case, a system, a grid and
a Monte Carlo study): wrong types, missing and unknown keys, lists of the wrong length, NaN
and inf, negative or zero masses and lengths, inertias that break the triangle inequality,
non-orthonormal and zero rotations and vectors, huge numbers (beyond float range too), dates,
deeply nested lists, and on the text: empty files, non-UTF-8 bytes, a truncated file, a NUL
byte and nesting deeper than the TOML parser allows. Each mutated file is given to the CLI
in-process (:func:`spacecoop.cli.main`, stderr captured) and the outcome is checked by
:func:`_check_outcome`:

* exit 0 (or 1 for a run that diverged, which is a result): every run folder in ``--out``
  is complete (``complete.toml``);
* exit 2: stderr is exactly one line ``spacecoop: error: <file>: ...`` naming the mutated
  file and, for a change of the document (not of its bytes), a key of the document;
* anything else (an exception escaping ``main``, another exit code) fails the test.

A few subprocess runs (:func:`test_subprocess_exit_codes`) check the same from outside: the
exit code is 2, not a signal, and stderr holds no traceback.

Cost: the examples are derandomized (``derandomize=True``, the same on every run); a case that
still validates runs for 3 control periods (``--duration 0.003``); a study that validates is
not run (``run_study`` is replaced by a stub: its runs are the cases', held by the case
target), a system is given to ``spacecoop show``. The distinct error messages reached (file
names, numbers and values stripped) are counted in :data:`REACHED` and printed and held by
:func:`test_zz_distinct_errors_reached`.

Adding a file kind (tuning files of ``spacecoop tune``, URDF robots): append a
:class:`Target` to :data:`TARGETS` with a valid file, the command line to run it and, if the
kind is XML rather than TOML, ``toml=False`` (then only the byte mutations and
:data:`TEXT_EDITS` apply until a structured mutator is written for it).
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import io
import math
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spacecoop import cli
from spacecoop.experiments.cases import case_path
from spacecoop.model.presets import _preset_dir

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Target:
    """One kind of input file: a valid ``source`` file, the CLI arguments that use a copy of
    it (``argv(path, out)``), and whether it is TOML (structured mutations apply)."""

    name: str
    source: Path
    argv: Callable[[Path, Path], list[str]]
    toml: bool = True
    examples: int = 40
    #: extra files the source refers to by relative path, copied beside it
    beside: tuple[Path, ...] = field(default=())


def _run(path: Path, out: Path) -> list[str]:
    return ["run", str(path), "--out", str(out), "--duration", "0.003"]


#: The mutation targets. Colleagues' file kinds (tuning, URDF) are added here.
TARGETS: list[Target] = [
    Target("case", case_path("A-afismc-none"), _run, examples=45),
    Target("case-tsismc", case_path("A-tsismc-none"), _run, examples=25),
    Target(
        "system",
        Path(str(_preset_dir() / "paper.toml")),
        lambda p, o: ["show", str(p)],
        examples=70,
    ),
    Target(
        "study-grid",
        ROOT / "docs/studies/delay/study.toml",
        lambda p, o: ["study", str(p), "--out", str(o)],
        examples=35,
    ),
    Target(
        "study-mc",
        ROOT / "docs/studies/robustness/study.toml",
        lambda p, o: ["study", str(p), "--out", str(o)],
        examples=35,
    ),
]

#: Replacement values: wrong types, non-finite and huge numbers, signs and zeros.
SCALARS: list[Any] = [
    "text", "", True, 0, -1, 0.0, -0.001, 1e-300, 1e308, -1e308, 10**400, -(10**400),
    math.nan, math.inf, -math.inf, 2**63, datetime.date(2024, 6, 11), {}, [], {"x": 1},
]  # fmt: skip
#: Matrix-shaped replacements: a triangle-inequality-breaking inertia, a non-orthonormal and
#: a zero rotation, an asymmetric matrix.
MATRICES: list[Any] = [
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 3.0]],
    [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]],
    [[0.0] * 3] * 3,
    [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
]
#: Text-level edits applied after the document is written.
TEXT_EDITS = ("empty", "non-utf8", "truncate", "nul", "deep-nesting", "deep-table")


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path (keys and list indices) to a value in ``doc``."""
    out: list[tuple[Any, ...]] = []
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    )
    for key, value in items:
        out.append((*prefix, key))
        out += _paths(value, (*prefix, key))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _deep(depth: int) -> Any:
    value: Any = 1.0
    for _ in range(depth):
        value = [value]
    return value


@st.composite
def replacement(draw: st.DrawFn, old: Any) -> Any:
    """A value to put where ``old`` was."""
    kinds = ["scalar", "matrix", "deep"]
    if isinstance(old, list):
        kinds += ["shorter", "longer", "nan-in", "zeros", "huge-in"]
    kind = draw(st.sampled_from(kinds))
    if kind == "scalar":
        return draw(st.sampled_from(SCALARS))
    if kind == "matrix":
        return draw(st.sampled_from(MATRICES))
    if kind == "deep":
        return _deep(draw(st.integers(2, 60)))
    if kind == "shorter":
        return old[: draw(st.integers(0, max(0, len(old) - 1)))]
    if kind == "longer":
        return old + old[:1] * draw(st.integers(1, 3)) if old else [1.0]
    new = copy.deepcopy(old)
    if new:
        k = draw(st.integers(0, len(new) - 1))
        value = {"nan-in": math.nan, "huge-in": 10**400, "zeros": 0.0}[kind]
        new = [0.0] * len(new) if kind == "zeros" else new
        if kind != "zeros":
            new[k] = value
    return new


@st.composite
def mutation(draw: st.DrawFn, doc: dict[str, Any]) -> tuple[dict[str, Any], set[str]]:
    """``doc`` changed in one to three places, and the keys changed (for the message)."""
    doc = copy.deepcopy(doc)
    keys: set[str] = set()
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _get(doc, path[:-1])
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown"]))
        keys.update(k for k in path if isinstance(k, str))
        if op == "delete":
            del parent[path[-1]]
        elif op == "unknown":
            table = parent[path[-1]] if isinstance(parent[path[-1]], dict) else parent
            if isinstance(table, dict):
                table["bogus_key"] = 1.0
                keys.add("bogus_key")
        else:  # a copy: later changes must not reach the shared SCALARS and MATRICES
            parent[path[-1]] = copy.deepcopy(draw(replacement(parent[path[-1]])))
    return doc, keys


def _edit_text(data: bytes, edit: str, at: int) -> bytes:
    at = at % max(1, len(data))
    if edit == "empty":
        return b""
    if edit == "non-utf8":
        return data[:at] + b"\xff\xfe\xc3" + data[at:]
    if edit == "truncate":
        return data[:at]
    if edit == "nul":
        return data[:at] + b"\x00" + data[at:]
    if edit == "deep-nesting":  # deeper than tomllib's recursion allows
        return data + b"\ndeep = " + b"[" * 3000 + b"]" * 3000 + b"\n"
    return data + b"\ndeep = " + b"{a = " * 3000 + b"1" + b"}" * 3000 + b"\n"


#: Distinct error messages reached (file, numbers and quoted values stripped) -> an example.
REACHED: dict[str, str] = {}


def _template(line: str, path: Path) -> str:
    line = line.replace(str(path), "<file>")
    line = re.sub(r"got .*$", "got ...", line)
    line = re.sub(r"\[.*\]|datetime\.date\([^)]*\)|\b(inf|nan|True|False)\b", "<value>", line)
    line = re.sub(r"'[^']*'|\"[^\"]*\"", "'.'", line)
    return re.sub(r"[-+]?\d[\d.e+-]*", "#", line)


def _stub_study(*args: Any, **kwargs: Any) -> Any:
    """Stands in for :func:`run_study`: the study validated (``load_study``); not run."""
    return type("Outcome", (), {"interrupted": False})()


def _call_cli(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> tuple[int, str]:
    """``spacecoop argv`` in this process: (exit code, stderr)."""
    import signal

    import spacecoop.experiments.studies.run as study_run

    err, outbuf = io.StringIO(), io.StringIO()
    term = signal.getsignal(signal.SIGTERM)
    with monkeypatch.context() as mp:
        mp.setattr(study_run, "run_study", _stub_study)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(outbuf):
            try:
                code = cli.main(argv)
            except SystemExit as exc:  # argparse
                code = int(exc.code or 0)
            finally:
                signal.signal(signal.SIGTERM, term)
    return code, err.getvalue()


def _check_outcome(
    argv: list[str], code: int, stderr: str, path: Path, out: Path, keys: set[str] | None
) -> None:
    """The contract of the module docstring; ``keys`` None for a text-level edit."""
    if code == 0 or (code == 1 and argv[0] == "run"):  # 1: the run diverged (a result)
        for folder in out.iterdir() if out.is_dir() else ():
            if folder.is_dir() and ".old-" not in folder.name:
                assert (folder / "complete.toml").is_file(), f"partial run folder {folder}"
        return
    assert code == 2, (code, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    line = lines[0]
    assert line.startswith("spacecoop: error: "), line
    assert str(path) in line, f"the message does not name the file: {line}"
    if keys is not None:
        named = [k for k in keys | DOC_KEYS if re.search(rf"\b{re.escape(k)}\b", line)]
        assert named, f"the message names no key of the document: {line}"
    assert not out.exists() or not any(out.iterdir()), f"{out} left after an error"
    REACHED.setdefault(_template(line, path), line)


def _all_keys(doc: Any) -> set[str]:
    return {k for p in _paths(doc) for k in p if isinstance(k, str)}


DOCS = {t.name: tomllib.loads(t.source.read_text(encoding="utf-8")) for t in TARGETS if t.toml}
#: Every key of every valid document (an error may name another key than the one changed,
#: e.g. ``run.duration_s`` after a change of ``run.control_period_s``).
DOC_KEYS = set().union(*(_all_keys(d) for d in DOCS.values())) | {"bogus_key"}


def _setup(target: Target, folder: Path, data: bytes) -> Path:
    path = folder / f"mutated-{target.name}{target.source.suffix}"
    path.write_bytes(data)
    return path


def _prepared(target: Target) -> Callable[[bytes], tuple[Path, Path, Any]]:
    def make(data: bytes) -> tuple[Path, Path, Any]:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
        for extra in target.beside:
            shutil.copy(extra, folder / extra.name)
        return _setup(target, folder, data), folder / "out", tmp

    return make


_SETTINGS = dict(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@pytest.mark.parametrize("target", [t for t in TARGETS if t.toml], ids=lambda t: t.name)
def test_mutated_documents(target: Target, monkeypatch: pytest.MonkeyPatch) -> None:
    doc = DOCS[target.name]

    @settings(max_examples=target.examples, **_SETTINGS)  # type: ignore[arg-type]
    @given(mutation(doc))
    def check(mutated: tuple[dict[str, Any], set[str]]) -> None:
        new, keys = mutated
        try:
            data = tomli_w.dumps(new).encode()
        except (TypeError, ValueError):  # e.g. a list mixing tables and values: not TOML
            return
        path, out, tmp = _prepared(target)(data)
        with tmp:
            argv = target.argv(path, out)
            code, err = _call_cli(argv, monkeypatch)
            _check_outcome(argv, code, err, path, out, keys)

    check()


@pytest.mark.parametrize("target", TARGETS, ids=lambda t: t.name)
def test_mutated_bytes(target: Target, monkeypatch: pytest.MonkeyPatch) -> None:
    data = target.source.read_bytes()

    @settings(max_examples=12, **_SETTINGS)  # type: ignore[arg-type]
    @given(st.sampled_from(TEXT_EDITS), st.integers(0, 10**6))
    def check(edit: str, at: int) -> None:
        path, out, tmp = _prepared(target)(_edit_text(data, edit, at))
        with tmp:
            argv = target.argv(path, out)
            code, err = _call_cli(argv, monkeypatch)
            _check_outcome(argv, code, err, path, out, None)

    check()


@pytest.mark.parametrize(
    ("target", "edit"),
    [("case", "non-utf8"), ("system", "deep-nesting"), ("study-grid", "empty")],
)
def test_subprocess_exit_codes(target: str, edit: str, tmp_path: Path) -> None:
    """From outside: exit code 2 (not a signal, not 1 from a traceback), one stderr line."""
    (t,) = [t for t in TARGETS if t.name == target]
    path = _setup(t, tmp_path, _edit_text(t.source.read_bytes(), edit, 100))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "spacecoop.cli", *t.argv(path, out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and str(path) in proc.stderr, proc.stderr
    assert not out.exists()


def test_zz_distinct_errors_reached() -> None:
    """The generator reaches many different errors (runs after the tests above, in the same
    module's worker); ``pytest -s`` prints them."""
    if not REACHED:
        pytest.skip("run with the tests above")
    print(f"\n{len(REACHED)} distinct error messages:")
    for template in sorted(REACHED):
        print("  ", REACHED[template])
    assert len(REACHED) >= 25
