"""Fuzzing the study loader through the CLI: accept, or exit 2 naming the key path; never crash.

Every example runs ``workbench validate`` and ``workbench run --dry-run`` in this process through
``workbench.cli.main`` (exit 0 success, 2 bad input, 1 unexpected failure). The contract:

* a valid study (``valid_studies``) exits 0 for both commands;
* a study broken at a known key path exits 2, and a line of the message names that path (or a
  mapping above it) as ``file:line key.path: message``;
* whatever the input, the exit code is 0 or 2, never 1, and no traceback is printed.

The examples add up to more than 1 000 (see ``EXAMPLES``); a few subprocess runs check the
installed console script the same way.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings

from tests.reliability import strategies as fz
from workbench.cli import main

EXAMPLES = {
    "valid": 150, "wrong_type": 130, "unknown_key": 130, "non_finite": 100, "extreme": 130,
    "huge": 25, "controller_sweep": 100, "deep": 30, "unicode": 100, "yaml": 130, "top": 60, "duplicate": 80,
}
assert sum(EXAMPLES.values()) >= 1000


def _settings(name: str):
    return settings(max_examples=EXAMPLES[name], deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


_COUNTER = itertools.count()


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _write(folder: Path, text: str | bytes) -> Path:
    path = folder / f"study-{next(_COUNTER)}.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _error_lines(path: Path, err: str) -> list[str]:
    """The ``key.path: message`` part of every ``file:line`` line of an error message."""
    head = re.compile(rf"^(?:workbench: error: )?{re.escape(str(path))}:(\d+) ")
    out = []
    for line in err.split("\n"):
        match = head.match(line)
        if match:
            assert int(match.group(1)) >= 1, line
            out.append(line[match.end():])
    return out


def _names(rest: str, keys: tuple) -> bool:
    """Whether an error line names the key path ``keys``, a mapping above it or a key below it."""
    parts = [str(k) for k in keys]
    full = ".".join(parts)
    prefixes = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
    return any(rest.startswith(p + ": ") for p in prefixes) or (bool(full) and rest.startswith(full + "."))


def check(folder: Path, text: str | bytes, *, expect: int | None = None,
          keys: tuple | None = None) -> tuple[int, list[str]]:
    """Run validate and run --dry-run on a file; assert the contract.

    Returns the exit status and the ``key.path: message`` lines of ``validate``.
    """
    path = _write(folder, text)
    out_dir = folder / "out"
    codes = []
    for argv in (["validate", str(path)], ["run", str(path), "--dry-run", "--out", str(out_dir)]):
        code, out, err = _cli(*argv)
        assert "Traceback" not in err and "Traceback" not in out, err
        assert code in (0, 2), f"{argv[0]} exited {code}: {err}\n--- file ---\n{text!r}"
        if code == 2:
            lines = _error_lines(path, err)
            assert lines, f"no file:line key.path line in {err!r}"
            if keys is not None:
                assert any(_names(rest, keys) for rest in lines), (
                    f"expected the key path {'.'.join(map(str, keys))}, got:\n{err}")
        else:
            assert err == "", err
        codes.append((code, err))
    (validate_code, validate_err), (run_code, _) = codes
    assert validate_code == run_code, "validate and run --dry-run disagree"
    assert not out_dir.exists(), "--dry-run wrote results"
    if expect is not None:
        assert validate_code == expect, f"expected exit {expect}, got {validate_code}: {validate_err}\n{text}"
    return validate_code, _error_lines(path, validate_err)


@_settings("valid")
@given(study=fz.valid_studies())
def test_valid_studies_are_accepted(folder, study):
    check(folder, fz.dump(study), expect=0)


@_settings("wrong_type")
@given(broken=fz.wrong_type())
def test_wrong_types_name_their_key_path(folder, broken):
    check(folder, broken.text, expect=2, keys=broken.path)


@_settings("unknown_key")
@given(broken=fz.unknown_key())
def test_unknown_keys_name_their_key_path(folder, broken):
    check(folder, broken.text, expect=2, keys=broken.path)


@_settings("non_finite")
@given(broken=fz.non_finite())
def test_nan_and_inf_are_refused_at_their_key_path(folder, broken):
    check(folder, broken.text, expect=2, keys=broken.path)


@_settings("extreme")
@given(broken=fz.extreme_value())
def test_extreme_values_are_accepted_or_refused_cleanly(folder, broken):
    check(folder, broken.text)


@_settings("huge")
@given(broken=fz.huge_sweep())
def test_huge_sweeps_are_refused_before_they_are_built(folder, broken):
    _, lines = check(folder, broken.text, expect=2, keys=("sweep",))
    assert any("more than" in rest or "less than or equal to 1000000" in rest for rest in lines), lines


@_settings("controller_sweep")
@given(broken=fz.controller_sweep())
def test_sweeps_of_controller_fields_load_only_if_every_point_is_valid(folder, broken):
    code, _ = check(folder, broken.text, keys=broken.path)
    if code == 0:
        # What loads expands: every point is a valid study (no error later, in a run).
        from workbench.study.cases import expand
        from workbench.study.loader import load_study

        assert expand(load_study(_write(folder, broken.text)))


@_settings("deep")
@given(broken=fz.deep_nesting())
def test_deep_nesting_is_refused(folder, broken):
    _, lines = check(folder, broken.text, expect=2)
    assert any(rest.startswith("(yaml): ") or _names(rest, broken.path) for rest in lines), lines


@_settings("unicode")
@given(broken=fz.unicode_text())
def test_unicode_values_are_accepted_or_refused_at_their_key_path(folder, broken):
    keys = broken.path if broken.kind == "lone_surrogate" else None
    code, lines = check(folder, broken.text, expect=2 if broken.kind == "lone_surrogate" else None,
                        keys=keys)
    if broken.path == ("description",) and broken.kind == "unicode":
        assert code == 0, lines


@_settings("yaml")
@given(broken=fz.yaml_corruption())
def test_corrupted_yaml_is_accepted_or_refused_cleanly(folder, broken):
    check(folder, broken.text)


@_settings("top")
@given(broken=fz.non_mapping())
def test_non_mapping_top_level_is_refused(folder, broken):
    _, lines = check(folder, broken.text, expect=2)
    assert any(rest.startswith(("(top level): ", "(yaml): ", "(file): ")) for rest in lines), lines


@_settings("duplicate")
@given(broken=fz.duplicated_key())
def test_duplicated_keys_are_refused(folder, broken):
    _, lines = check(folder, broken.text, expect=2)
    assert any(f"duplicated key '{broken.path[0]}'" in rest for rest in lines), lines


# ---------------------------------------------------------------------------------------------
# the same contract through the installed console script (a few files)


def _console() -> list[str]:
    script = Path(sys.executable).with_name("workbench")
    return [str(script)] if script.exists() else [sys.executable, "-m", "workbench.cli"]


SMOKE = {
    "valid": ("name: ok\ncontrollers:\n  l: {kind: lqr}\nscenarios:\n  - {kind: initial_tilt}\n", 0, None),
    "unknown_key": ("name: ok\ncontrollers:\n  l: {kind: lqr, gains: 3}\n", 2, "controllers.l.gains"),
    "nan": ("name: ok\nmodel: {params: {com_height: .nan}}\ncontrollers:\n  l: {kind: lqr}\n", 2, "model.params.com_height"),
    "yaml": ("name: ok\ncontrollers: {l: {kind: lqr}\n", 2, "(yaml)"),
    "top": ("- a\n- b\n", 2, "(top level)"),
    "duplicate": ("name: ok\ncontrollers:\n  l: {kind: lqr}\n  l: {kind: lqr}\n", 2, "controllers.l"),
    "deep": ("name: ok\ncontrollers: " + "[" * 5000 + "]" * 5000 + "\n", 2, "(yaml)"),
    "huge": ("name: ok\ncontrollers:\n  l: {kind: lqr}\nsweep:\n  random: {n: 1000000, ranges: {model.slope_deg: [0, 1]}}\n"
             "  lhs: {n: 1000000, ranges: {model.params.com_height: [0.5, 1]}}\n", 2, "sweep"),
}


@pytest.mark.slow
def test_console_script_smoke(tmp_path):
    def call(name, text):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        argv = ["validate", str(path)] if name != "valid" else ["run", str(path), "--dry-run"]
        return path, subprocess.run(_console() + argv, capture_output=True, text=True,
                                    timeout=120, cwd=tmp_path)

    # The calls are independent (one file each; none writes anything, as checked at the end), so
    # they run side by side, one per core (each is mostly the interpreter start and the import);
    # every result is then checked exactly as before, in the same order.
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        calls = {name: pool.submit(call, name, text) for name, (text, _, _) in SMOKE.items()}
    for name, (text, expect, key) in SMOKE.items():
        path, proc = calls[name].result()
        assert "Traceback" not in proc.stderr, proc.stderr
        assert proc.returncode == expect, (name, proc.returncode, proc.stderr)
        if key is not None:
            assert f"{path}:" in proc.stderr and f" {key}" in proc.stderr, (name, proc.stderr)
    assert not (tmp_path / "results").exists()


def test_strategies_break_what_they_say(folder):
    """The fuzzers' premise: the texts they call valid load, the ones they break do not."""
    study = {"name": "ok", "controllers": {"l": {"kind": "lqr"}}}
    assert yaml.safe_load(fz.dump(study)) == study
    assert fz.leaves(study) == [("name",), ("controllers", "l", "kind")]
    assert fz.mappings(study) == [(), ("controllers",), ("controllers", "l")]
    check(folder, fz.dump(study), expect=0)
    check(folder, fz.dump({**study, "name": [1]}), expect=2, keys=("name",))
    check(folder, "name: ok\nname: ok\ncontrollers: {l: {kind: lqr}}\n", expect=2, keys=("name",))


# What the fuzzing found before the fixes in loader.py and schema.py — crashes (exit 1), hangs,
# silently accepted input and messages without their key path — each with the key path the
# message must now name (docs/reliability.md, "Crashes found and fixed").
FOUND = {
    "sqp_iterations sampled between integers (exit 1 in run --dry-run)": (
        "name: ok\ncontrollers:\n  m: {kind: nmpc}\n"
        "sweep: {random: {n: 3, ranges: {controllers.m.sqp_iterations: [1, 5]}}}\n", "sweep"),
    "horizon and dt valid alone, not together (exit 1 in run --dry-run)": (
        "name: ok\ncontrollers:\n  m: {kind: nmpc}\n"
        "sweep: {grid: {controllers.m.horizon_s: [0.05], controllers.m.dt_s: [0.04]}}\n", "sweep"),
    "MPC horizon of infinitely many steps (OverflowError, exit 1)": (
        "name: ok\ncontrollers:\n  m: {kind: nmpc, horizon_s: 1e300, dt_s: 1e-300}\n", "controllers.m"),
    "nesting deeper than the recursion limit (RecursionError, exit 1)": (
        "name: ok\nmodel: " + "{a: " * 3000 + "1" + "}" * 3000 + "\ncontrollers:\n  l: {kind: lqr}\n", "(yaml)"),
    "random x lhs of 10^12 points (hang: the product was built before the size check)": (
        "name: ok\ncontrollers:\n  l: {kind: lqr}\nsweep:\n"
        "  random: {n: 1000000, ranges: {model.slope_deg: [0, 1]}}\n"
        "  lhs: {n: 1000000, ranges: {model.params.com_height: [0.5, 1]}}\n", "sweep"),
    "billion-laughs aliases (pydantic would expand 10^9 values)": (
        "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n"
        + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 9))
        + "name: ok\ncontrollers: {l: {kind: lqr}}\n", "(yaml)"),
    "recursive alias (was refused by pydantic, now named as such)": ("name: ok\ncontrollers: &c {l: *c}\n", "controllers.l"),
    "duplicated key (silently kept the last)": (
        "name: ok\nmodel: {kind: planar}\nmodel: {kind: spatial}\ncontrollers: {l: {kind: lqr}}\n", "model"),
    "negative sampling seed (named only 'sweep')": (
        "name: ok\ncontrollers: {l: {kind: lqr}}\n"
        "sweep: {random: {n: 2, seed: -1, ranges: {model.slope_deg: [0, 1]}}}\n", "sweep.random.seed"),
    "controller name with '-' in a cross-field error (named '(top level)')": (
        "name: ok\ncontrollers:\n  my-lqr: {kind: lqr, q_diag: [1, 1, 1], r_diag: [1]}\n", "controllers.my-lqr.q_diag"),
    "lone surrogate in a key": ('name: ok\n"\\ud800": 1\ncontrollers: {l: {kind: lqr}}\n', "\\ud800"),
}


@pytest.mark.parametrize("text, key", FOUND.values(), ids=list(FOUND))
def test_found_crashes_are_clean_errors(folder, text, key):
    _, lines = check(folder, text, expect=2)
    assert any(rest.startswith(key + ": ") for rest in lines), lines


def test_several_problems_give_one_line_each(folder):
    text = "name: ok\ncontrollers:\n  l: {kind: lqr, integral: maybe}\nmodel: {slope_deg: 95}\nzz: 1\n"
    path = _write(folder, text)
    code, _, err = _cli("validate", str(path))
    assert code == 2
    named = {rest.split(": ", 1)[0] for rest in _error_lines(path, err)}
    assert {"controllers.l.integral", "model.slope_deg", "zz"} <= named, err
