"""Hypothesis strategies for study files: valid studies, and broken ones whose fault is known.

``valid_studies()`` draws study mappings that the schema must accept (every value inside its
documented bounds, cross-field rules respected). The mutation strategies take such a study and
break it in one known place, returning ``Broken(text, path, kind)``: the YAML text, the key path of
the fault (a tuple; empty where the fault has no key path, e.g. a YAML syntax error) and what was
done. Texts are dumped without line wrapping so that line-level edits stay meaningful.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import yaml
from hypothesis import strategies as st

__all__ = [
    "Broken",
    "valid_studies",
    "dump",
    "leaves",
    "mappings",
    "wrong_type",
    "unknown_key",
    "non_finite",
    "extreme_value",
    "huge_sweep",
    "controller_sweep",
    "deep_nesting",
    "unicode_text",
    "yaml_corruption",
    "non_mapping",
    "duplicated_key",
]

# ---------------------------------------------------------------------------------------------
# valid studies


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


positive = _floats(1e-3, 1e3)
NAME = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_-]{0,12}", fullmatch=True)
STUDY_NAME = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,20}", fullmatch=True).filter(
    lambda s: ".." not in s)

BRYSON_FIELDS = ("theta_rad", "pitch_deg", "theta_dot_rad_s", "pitch_rate_deg_s",
                 "theta_int_rad_times_s", "torque_Nm", "yaw_deg", "yaw_rate_deg_s",
                 "yaw_int_deg_times_s")
DIMENSIONS = {"planar": (4, 1, 1), "spatial": (10, 3, 3)}
# Parameter ranges every model kind accepts (no friction: the 3-D model refuses it).
PARAM_RANGES = {
    "body_mass": (1.0, 300.0), "ball_mass": (0.1, 20.0), "ball_radius": (0.02, 0.5),
    "ball_inertia": (1e-3, 1.0), "body_pitch_inertia": (0.1, 50.0),
    "body_roll_inertia": (0.1, 50.0), "com_height": (0.05, 3.0), "gravity": (1.0, 20.0),
    "wheel_radius": (0.01, 0.2), "wheel_mass": (0.0, 5.0), "wheel_inertia": (0.0, 0.1),
    "body_yaw_inertia": (0.1, 10.0), "wheel_zenith_deg": (10.0, 80.0),
    "wheel_azimuth_deg": (-180.0, 180.0),
}
# Paths a sweep or limit may vary in any study, with the range the schema accepts.
SWEEPABLE = {
    "model.params.body_mass": (1.0, 300.0),
    "model.params.com_height": (0.05, 3.0),
    "model.params.body_pitch_inertia": (0.1, 50.0),
    "model.params.ball_radius": (0.02, 0.5),
    "model.slope_deg": (-60.0, 60.0),
    "model.torque_limit_Nm": (0.5, 100.0),
}


@st.composite
def _bryson(draw):
    fields = draw(st.lists(st.sampled_from(BRYSON_FIELDS), unique=True, max_size=4))
    return {f: draw(positive) for f in fields}


@st.composite
def _weights(draw, spec: dict, kind: str):
    """Bryson maxima, explicit diagonals of the right length, or neither."""
    choice = draw(st.sampled_from(["none", "bryson", "diag"]))
    if choice == "bryson":
        spec["bryson"] = draw(_bryson())
    elif choice == "diag":
        nx, nu, n_int = DIMENSIONS[kind]
        n = nx + (n_int if spec.get("integral", True) else 0)
        spec["q_diag"] = draw(st.lists(_floats(0.0, 1e3), min_size=n, max_size=n))
        spec["r_diag"] = draw(st.lists(positive, min_size=nu, max_size=nu))
    return spec


@st.composite
def _controller(draw, model_kind: str):
    kind = draw(st.sampled_from(["lqr", "lqr_tuned", "nmpc", "lqr_per_plane"]))
    spec: dict = {"kind": kind}
    if kind == "lqr":
        if draw(st.booleans()):
            spec["integral"] = draw(st.booleans())
        draw(_weights(spec, model_kind))
        if draw(st.booleans()):
            spec["discrete_hz"] = draw(_floats(1.0, 1e3))
        if draw(st.booleans()):
            spec["sample_hz"] = draw(_floats(1.0, 1e3))
    elif kind == "lqr_tuned":
        if draw(st.booleans()):
            spec["search"] = {"levels": draw(st.integers(1, 9)),
                              "refine_rounds": draw(st.integers(0, 50))}
        if draw(st.booleans()):
            lo = draw(_floats(0.0, 5.0))
            spec["requirements"] = {"settling_window_s": [lo, lo + draw(_floats(0.0, 5.0))],
                                    "noise_attenuation": draw(_floats(0.0, 0.99))}
    elif kind == "nmpc":
        if draw(st.booleans()):
            spec["integral"] = draw(st.booleans())
        draw(_weights(spec, model_kind))
        dt = draw(_floats(0.005, 0.1))
        spec["dt_s"] = dt
        spec["horizon_s"] = dt * draw(st.integers(2, 60))
        backend = draw(st.sampled_from(["rti", "rti_sparse", "ipopt"]))
        spec["backend"] = backend
        if backend != "rti_sparse" and draw(st.booleans()):
            spec["torque_rate_limit_Nm_s"] = draw(positive)
        if draw(st.booleans()):
            spec["tilt_limit_deg"] = draw(_floats(0.5, 89.0))
            spec["tilt_constraint"] = draw(st.sampled_from(["soft", "hard"]))
        if draw(st.booleans()):
            spec["sqp_iterations"] = draw(st.integers(1, 20))
    else:
        if draw(st.booleans()):
            spec["bryson"] = draw(_bryson())
        if draw(st.booleans()):
            spec["sample_hz"] = draw(_floats(1.0, 1e3))
    return spec


_SCENARIO_FIELDS = {
    "initial_tilt": {"pitch_deg": _floats(-30, 30), "duration_s": _floats(0.1, 20)},
    "velocity_pulse": {"rate_rad_s": _floats(-10, 10), "hold_s": _floats(0.1, 10),
                       "start_s": _floats(0, 5), "after_s": _floats(0.1, 10),
                       "direction_deg": _floats(-180, 180)},
    "trapezoid": {"accel_rad_s2": _floats(0.1, 10), "rate_rad_s": _floats(-10, 10),
                  "hold_s": _floats(0.1, 10), "start_s": _floats(0, 5), "after_s": _floats(0.1, 10)},
    "push": {"weight_fraction": _floats(0, 0.5), "force_N": st.one_of(st.none(), _floats(-100, 100)),
             "push_s": _floats(0.01, 2), "start_s": _floats(0, 5), "duration_s": _floats(0.1, 20),
             "direction_deg": _floats(-180, 180)},
    "turn": {"rate_rad_s": _floats(-10, 10), "yaw_rate_deg_s": _floats(-90, 90),
             "accel_rad_s2": _floats(0.1, 10), "straight_s": _floats(0.1, 5),
             "turn_s": _floats(0.1, 5), "after_s": _floats(0.1, 5)},
    "slope": {"slope_deg": _floats(-60, 60), "duration_s": _floats(0.1, 20)},
}


@st.composite
def _scenario(draw):
    kind = draw(st.sampled_from(sorted(_SCENARIO_FIELDS)))
    fields = _SCENARIO_FIELDS[kind]
    chosen = draw(st.lists(st.sampled_from(sorted(fields)), unique=True))
    return {"kind": kind, **{name: draw(fields[name]) for name in chosen}}


@st.composite
def _values(draw, path: str, n: int):
    lo, hi = SWEEPABLE[path]
    return draw(st.lists(_floats(lo, hi), min_size=n, max_size=n))


@st.composite
def _sweep(draw):
    """A small sweep (at most 3 x 3 x 3 x 3 points) over disjoint paths."""
    paths = draw(st.lists(st.sampled_from(sorted(SWEEPABLE)), unique=True, min_size=1, max_size=4))
    parts = draw(st.lists(st.sampled_from(["grid", "zip", "random", "lhs"]), unique=True,
                          min_size=1, max_size=min(4, len(paths))))
    sweep: dict = {}
    for i, part in enumerate(parts):
        mine = paths[i::len(parts)]
        if part == "grid":
            sweep["grid"] = {p: draw(_values(p, draw(st.integers(1, 3)))) for p in mine}
        elif part == "zip":
            n = draw(st.integers(1, 3))
            sweep["zip"] = {p: draw(_values(p, n)) for p in mine}
        else:
            ranges = {}
            for p in mine:
                lo, hi = SWEEPABLE[p]
                a, b = sorted(draw(st.lists(_floats(lo, hi), min_size=2, max_size=2)))
                ranges[p] = [a, b]
            spec = {"n": draw(st.integers(1, 3)), "ranges": ranges}
            if draw(st.booleans()):
                spec["seed"] = draw(st.integers(0, 2**64))
            sweep[part] = spec
    return sweep


@st.composite
def _limit(draw, controllers: list[str], n_scenarios: int):
    path = draw(st.sampled_from(sorted(SWEEPABLE)))
    lo, hi = SWEEPABLE[path]
    a = draw(_floats(lo, hi - 1e-3 * (hi - lo)))
    b = draw(_floats(a + 1e-4 * (hi - lo), hi))
    criteria = ["linear_stable"] + (["upright", "settles", "meets_requirements"] if n_scenarios else [])
    limit = {"parameter": path, "range": [a, b], "criterion": draw(st.sampled_from(criteria))}
    if draw(st.booleans()):
        limit["gain"] = draw(st.sampled_from(["fixed", "retuned"]))
    if draw(st.booleans()):
        limit["controller"] = draw(st.sampled_from(controllers))
    if draw(st.booleans()):
        limit["scan_points"] = draw(st.integers(3, 2001))
    if draw(st.booleans()):
        limit["tolerance"] = draw(positive)
    if n_scenarios and draw(st.booleans()):
        limit["scenarios"] = draw(st.lists(st.integers(0, n_scenarios - 1), max_size=3))
    return limit


@st.composite
def valid_studies(draw) -> dict:
    """A study mapping the schema must accept."""
    kind = draw(st.sampled_from(["planar", "spatial"]))
    model: dict = {"kind": kind}
    if draw(st.booleans()):
        names = draw(st.lists(st.sampled_from(sorted(PARAM_RANGES)), unique=True, max_size=4))
        model["params"] = {n: draw(_floats(*PARAM_RANGES[n])) for n in names}
    if draw(st.booleans()):
        model["slope_deg"] = draw(_floats(-60, 60))
    if draw(st.booleans()):
        model["torque_limit_Nm"] = draw(_floats(0.5, 100))
    if kind == "planar" and draw(st.booleans()):
        model["friction"] = draw(st.sampled_from(["auto", "none", "smooth"]))
        model["coordinates"] = draw(st.sampled_from(["absolute", "relative"]))
    if kind == "spatial" and draw(st.booleans()):
        model["compare_planar"] = draw(st.booleans())
    names = draw(st.lists(NAME, unique=True, min_size=1, max_size=3))
    study: dict = {
        "name": draw(STUDY_NAME),
        "model": model,
        "controllers": {n: draw(_controller(kind)) for n in names},
    }
    if draw(st.booleans()):
        study["description"] = draw(st.text(alphabet="abcdefgh ", max_size=30))
    scenarios = draw(st.lists(_scenario(), max_size=3))
    if scenarios or draw(st.booleans()):
        study["scenarios"] = scenarios
    if draw(st.booleans()):
        study["sweep"] = draw(_sweep())
    if draw(st.booleans()):
        study["limits"] = draw(st.lists(_limit(names, len(scenarios)), max_size=2))
    if draw(st.booleans()):
        execution: dict = {"executor": draw(st.sampled_from(["local", "dask"])),
                           "workers": draw(st.integers(1, 256)),
                           "chunk_size": draw(st.integers(1, 10_000)),
                           "trajectories": draw(st.sampled_from(["report", "all", "none"])),
                           "trajectory_rate_Hz": draw(st.one_of(st.none(), _floats(1, 1000))),
                           "failure_trajectories": draw(st.integers(0, 1000)),
                           "disk_budget_MB": draw(_floats(1, 1e6)),
                           "tables": draw(st.sampled_from(["auto", "csv", "parquet", "csv+parquet"]))}
        if draw(st.booleans()):
            execution["sim"] = {"dt_s": draw(_floats(1e-4, 1e-2)),
                                "fall_pitch_deg": draw(_floats(1, 179)),
                                "compile": draw(st.sampled_from(["auto", "jit", "none"]))}
        study["execution"] = execution
    if draw(st.booleans()):
        study["analysis"] = {"linear": draw(st.booleans())}
    return study


def dump(data, *, allow_unicode: bool = True) -> str:
    """Block-style YAML without line wrapping."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=10**9,
                          allow_unicode=allow_unicode)


# ---------------------------------------------------------------------------------------------
# where to break a study


def leaves(data, path: tuple = ()) -> list[tuple]:
    """Key paths of every scalar (and every empty container) in a nested mapping."""
    if isinstance(data, dict) and data:
        return [p for k, v in data.items() for p in leaves(v, path + (k,))]
    if isinstance(data, list) and data:
        return [p for i, v in enumerate(data) for p in leaves(v, path + (i,))]
    return [path]


def mappings(data, path: tuple = ()) -> list[tuple]:
    """Key paths of every mapping in a nested structure (the top level is ``()``)."""
    out = [path] if isinstance(data, dict) else []
    children = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for k, v in children:
        out += mappings(v, path + (k,))
    return out


def _get(data, path):
    for k in path:
        data = data[k]
    return data


def _set(data, path, value):
    import copy

    out = copy.deepcopy(data)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


@dataclass(frozen=True)
class Broken:
    """A broken study: its YAML text, the key path of the fault (empty: none), what was done."""

    text: str | bytes
    path: tuple
    kind: str


# Values wrong for every field: a scalar field refuses a container, a list field a mapping
# entry, a mapping field a list.
_WRONG = st.sampled_from([[{"zz_bogus": 1}], {"zz_bogus": [1]}, [[1, 2]], {"zz_bogus": {}}])


@st.composite
def wrong_type(draw) -> Broken:
    study = draw(valid_studies())
    path = draw(st.sampled_from(leaves(study)))
    return Broken(dump(_set(study, path, draw(_WRONG))), path, "wrong_type")


KEY_TEXT = st.text(st.characters(blacklist_categories=("Cs", "Cc", "Zl", "Zp", "Zs"),
                                 blacklist_characters=":#'\"\\"), min_size=1, max_size=8)


@st.composite
def unknown_key(draw) -> Broken:
    study = draw(valid_studies())
    where = draw(st.sampled_from(mappings(study)))
    key = "zz_" + draw(KEY_TEXT)
    target = _get(study, where) if where else study
    value = 1 if where and where[-1] in ("grid", "zip", "ranges") else draw(st.sampled_from([1, "x", True]))
    changed = _set(study, where + (key,), value) if where else {**target, key: value}
    return Broken(dump(changed, allow_unicode=draw(st.booleans())), where + (key,), "unknown_key")


@st.composite
def non_finite(draw) -> Broken:
    study = draw(valid_studies())
    path = draw(st.sampled_from(leaves(study)))
    value = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    return Broken(dump(_set(study, path, value)), path, "non_finite")


EXTREMES = [0, -0.0, 5e-324, -5e-324, 1e-300, 1e300, -1e300, 1.7976931348623157e308,
            -1.7976931348623157e308, 10**20, -(10**20), 2**63, 2**64 + 1, -(2**63) - 1, 10**400]


@st.composite
def extreme_value(draw) -> Broken:
    study = draw(valid_studies())
    numeric = [p for p in leaves(study)
               if isinstance(_get(study, p), (int, float)) and not isinstance(_get(study, p), bool)]
    if not numeric:
        numeric = leaves(study)
    path = draw(st.sampled_from(numeric))
    return Broken(dump(_set(study, path, draw(st.sampled_from(EXTREMES)))), path, "extreme_value")


@st.composite
def huge_sweep(draw) -> Broken:
    """A sweep of more than a million points (the allowed maximum), or a sample size above it."""
    study = draw(valid_studies())
    how = draw(st.sampled_from(["grid", "sampled", "n"]))
    if how == "grid":
        paths = draw(st.lists(st.sampled_from(sorted(SWEEPABLE)), unique=True, min_size=2, max_size=4))
        base = math.ceil((1_000_001) ** (1 / len(paths)))
        sizes = [base + draw(st.integers(0, 5)) for _ in paths]
        grid = {}
        for p, n in zip(paths, sizes):
            lo, hi = SWEEPABLE[p]
            grid[p] = [lo + (hi - lo) * i / n for i in range(n)]
        study["sweep"] = {"grid": grid}
    elif how == "sampled":
        a, b = draw(st.lists(st.sampled_from(sorted(SWEEPABLE)), unique=True, min_size=2, max_size=2))
        n = draw(st.integers(1001, 1_000_000))
        m = draw(st.integers(1_000_001 // n + 1, 1_000_000))
        study["sweep"] = {"random": {"n": n, "ranges": {a: list(SWEEPABLE[a])}},
                          "lhs": {"n": m, "ranges": {b: list(SWEEPABLE[b])}}}
    else:
        p = draw(st.sampled_from(sorted(SWEEPABLE)))
        study["sweep"] = {"lhs": {"n": draw(st.integers(1_000_001, 10**12)),
                                  "ranges": {p: list(SWEEPABLE[p])}}}
    return Broken(dump(study), ("sweep",), "huge_sweep")


# Numeric fields of each controller kind a sweep may vary (some integer-valued, some bound to
# each other: an MPC horizon must cover two steps of dt_s).
CONTROLLER_FIELDS = {  # field -> (low, high, integer-valued) of the values the schema accepts
    "lqr": {"sample_hz": (1, 1e3, False), "discrete_hz": (1, 1e3, False),
            "bryson.pitch_deg": (0.1, 90, False), "bryson.torque_Nm": (0.1, 100, False)},
    "lqr_tuned": {"search.levels": (1, 9, True), "search.refine_rounds": (0, 50, True),
                  "sample_hz": (1, 1e3, False), "requirements.max_pitch_overshoot_deg": (0.1, 30, False)},
    "nmpc": {"horizon_s": (0.01, 2, False), "dt_s": (0.005, 0.5, False),
             "sqp_iterations": (1, 20, True), "tilt_limit_deg": (1, 89, False),
             "torque_limit_Nm": (1, 100, False)},
    "lqr_per_plane": {"sample_hz": (1, 1e3, False), "bryson.yaw_deg": (0.1, 90, False)},
}


def _field_values(lo: float, hi: float, integer: bool) -> st.SearchStrategy[float]:
    valid = st.integers(int(lo), int(hi)).map(float) if integer else _floats(lo, hi)
    return st.one_of(valid, valid, valid, _floats(-1.0, 2 * hi))


@st.composite
def controller_sweep(draw) -> Broken:
    """A sweep over a controller's own fields, with values the schema may or may not accept
    alone or in combination (fractions for integer fields, horizons shorter than two steps)."""
    study = draw(valid_studies())
    name = draw(st.sampled_from(sorted(study["controllers"])))
    fields = CONTROLLER_FIELDS[study["controllers"][name]["kind"]]
    chosen = draw(st.lists(st.sampled_from(sorted(fields)), unique=True, min_size=1, max_size=3))
    values = {f: _field_values(*fields[f]) for f in chosen}
    part = draw(st.sampled_from(["grid", "zip", "random", "lhs"]))
    paths = {f"controllers.{name}.{f}": values[f] for f in chosen}
    if part == "grid":
        sweep = {"grid": {p: draw(st.lists(v, min_size=1, max_size=3)) for p, v in paths.items()}}
    elif part == "zip":
        n = draw(st.integers(1, 3))
        sweep = {"zip": {p: draw(st.lists(v, min_size=n, max_size=n)) for p, v in paths.items()}}
    else:
        ranges = {p: sorted(draw(st.lists(v, min_size=2, max_size=2))) for p, v in paths.items()}
        sweep = {part: {"n": draw(st.integers(1, 4)), "ranges": ranges}}
    study["sweep"] = sweep
    return Broken(dump(study), ("sweep",), "controller_sweep")


_SENTINEL = "zz-deep-sentinel"


@st.composite
def deep_nesting(draw) -> Broken:
    """A leaf replaced by lists or mappings nested 10 to 3 000 levels deep (flow style)."""
    study = draw(valid_studies())
    path = draw(st.sampled_from(leaves(study)))
    depth = draw(st.one_of(st.integers(10, 200), st.integers(200, 3000)))
    if draw(st.booleans()):
        deep = "[" * depth + "1" + "]" * depth
    else:
        deep = "{a: " * depth + "1" + "}" * depth
    text = dump(_set(study, path, _SENTINEL))
    return Broken(text.replace(_SENTINEL, deep, 1), path, "deep_nesting")


@st.composite
def unicode_text(draw) -> Broken:
    """Arbitrary Unicode (no lone surrogates) as a string value, or lone surrogates escaped."""
    study = draw(valid_studies())
    path = draw(st.sampled_from(leaves(study) + [("name",), ("description",)]))
    if draw(st.integers(0, 4)) == 0:
        # YAML "\ud800" escapes give Python strings that are not valid Unicode.
        text = dump(_set(study, path, _SENTINEL))
        escaped = '"' + draw(st.sampled_from(["\\ud800", "x\\udfffy", "\\udbff\\udbff"])) + '"'
        return Broken(text.replace(_SENTINEL, escaped, 1), path, "lone_surrogate")
    value = draw(st.text(min_size=1, max_size=20))
    return Broken(dump(_set(study, path, value), allow_unicode=draw(st.booleans())), path, "unicode")


@st.composite
def yaml_corruption(draw) -> Broken:
    """Random edits of a valid file's text: special characters, deletions, tabs, truncation."""
    text = dump(draw(valid_studies()))
    for _ in range(draw(st.integers(1, 3))):
        edit = draw(st.sampled_from(["insert", "delete", "truncate", "tab", "dedent"]))
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        if edit == "insert":
            text = text[:i] + draw(st.sampled_from(list("{}[]:&*!|>'\"%@`,?-#\t") + ["\n  ", ": :"])) + text[i:]
        elif edit == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 10)):]
        elif edit == "truncate":
            text = text[:i]
        elif edit == "tab":
            text = text[:i] + "\t" + text[i:]
        else:
            lines = text.split("\n")
            j = draw(st.integers(0, len(lines) - 1))
            lines[j] = lines[j].lstrip()
            text = "\n".join(lines)
    return Broken(text, (), "yaml_corruption")


@st.composite
def non_mapping(draw) -> Broken:
    """Top levels that are not a mapping: sequences, scalars, nothing, or bytes."""
    how = draw(st.sampled_from(["yaml", "empty", "bytes"]))
    if how == "yaml":
        value = draw(st.one_of(
            st.lists(st.integers(), max_size=3), st.integers(), st.floats(), st.text(max_size=10),
            st.booleans(), st.none(), st.lists(st.dictionaries(st.text(max_size=3), st.integers(), max_size=2), max_size=2),
        ))
        return Broken(yaml.safe_dump(value), (), "non_mapping")
    if how == "empty":
        return Broken(draw(st.sampled_from(["", "\n", "# only a comment\n", "---\n", "...\n"])), (), "non_mapping")
    # Random bytes can be a mapping after all (b"::" is {":": None}): those are not drawn.
    return Broken(draw(st.binary(min_size=1, max_size=64).filter(_not_a_mapping)), (), "bytes")


def _not_a_mapping(data: bytes) -> bool:
    try:
        return not isinstance(yaml.safe_load(data.decode("utf-8")), dict)
    except (UnicodeDecodeError, yaml.YAMLError):
        return True


_KEY_LINE = re.compile(r"^( *)([A-Za-z_][A-Za-z0-9_]*):( |$)")


@st.composite
def duplicated_key(draw) -> Broken:
    """A ``key:`` line of a block mapping written twice in a row (same mapping, same key)."""
    study = draw(valid_studies())
    lines = dump(study).split("\n")
    candidates = [i for i, line in enumerate(lines) if _KEY_LINE.match(line)]
    i = draw(st.sampled_from(candidates))
    key = _KEY_LINE.match(lines[i]).group(2)
    # Writing the line again right after itself: a "key:" that opened a block becomes an empty
    # first occurrence; a "key: value" line is simply repeated.
    lines.insert(i + 1, lines[i])
    return Broken("\n".join(lines), (key,), "duplicated_key")
