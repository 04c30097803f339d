"""Loading study files: YAML (safe_load) → validated StudyConfig, errors with file:line key.path.

Before the schema sees a file, its YAML is checked for what the schema cannot see: duplicated keys
(YAML would silently keep the last), aliases that expand to more than ``MAX_ALIAS_EXPANSION``
values or refer to themselves, and text that is not valid Unicode. After the schema, every swept
path is checked at its values, the sweep size against ``MAX_SWEEP_POINTS`` (before any point is
built), and, where sweep values combine, every point: a study that loads always expands.
"""

from __future__ import annotations

import functools
import math
import re
import types
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any, Union

import yaml
from pydantic import BaseModel, TypeAdapter, ValidationError

from workbench.control.bryson import BrysonMaxima
from workbench.study.paths import PathError, assign_path, did_you_mean, get_path, set_path
from workbench.study.schema import StudyConfig
from workbench.study.sweep import iter_sweep_points

__all__ = ["StudyError", "load_study", "validate_study_dict", "apply_overrides", "design_value",
           "MAX_SWEEP_POINTS", "MAX_ALIAS_EXPANSION"]

MAX_SWEEP_POINTS = 1_000_000
MAX_ALIAS_EXPANSION = 1_000_000  # values added by re-using anchored nodes (*alias)

_KEYED = re.compile(r"^(limits|controllers|scenarios|sweep|model)(\.[A-Za-z0-9_-]+)+: ")
_MERGE_TAG = "tag:yaml.org,2002:merge"


class StudyError(ValueError):
    """An invalid study. ``lines`` are ``file:line key.path: message`` strings."""

    def __init__(self, lines: list[str]):
        super().__init__("\n".join(lines))
        self.lines = lines


def _node_line(root: yaml.Node | None, keys: list[Any]) -> int | None:
    """1-based line of the YAML node at the key path (the key's line for mappings)."""
    node, line = root, None
    for key in keys:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == str(key):
                    node, line = v, k.start_mark.line + 1
                    break
            else:
                return line if line is not None else (node.start_mark.line + 1)
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
            line = node.start_mark.line + 1
        else:
            break
    if line is None and node is not None:
        line = node.start_mark.line + 1
    return line


def _where(path: list[Any]) -> str:
    """``a.b.0.c`` (``(top level)`` for the empty path), with invalid Unicode escaped."""
    text = ".".join(str(k) for k in path) or "(top level)"
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def _node_problems(root: yaml.Node | None, source: str) -> list[str]:
    """What the schema cannot see in the YAML node graph (see the module docstring).

    Iterative, so that it works at any depth the YAML parser accepted.
    """
    if root is None:
        return []
    problems: list[str] = []
    size: dict[int, int] = {}  # id(node) -> number of values below it with aliases expanded
    unique = 0
    on_path: set[int] = set()
    # (node, key path, children expanded?)
    stack: list[tuple[yaml.Node, list[Any], bool]] = [(root, [], False)]
    while stack:
        node, path, expanded = stack.pop()
        nid = id(node)
        if expanded:
            on_path.discard(nid)
            if isinstance(node, yaml.MappingNode):
                children = [n for pair in node.value for n in pair]
            else:
                children = node.value
            size[nid] = 1 + sum(size.get(id(c), 0) for c in children)
            continue
        if nid in size:
            continue  # an alias of a node already checked
        if nid in on_path:
            problems.append(f"{source}:{node.start_mark.line + 1} {_where(path)}: "
                            "an alias refers to a node that contains it (recursive alias)")
            continue
        unique += 1
        if isinstance(node, yaml.ScalarNode):
            try:
                node.value.encode("utf-8")
            except UnicodeEncodeError:
                problems.append(f"{source}:{node.start_mark.line + 1} {_where(path)}: "
                                f"'{_where([node.value[:40]])}' is not valid Unicode (lone surrogate)")
            size[nid] = 1
            continue
        on_path.add(nid)
        stack.append((node, path, True))
        if isinstance(node, yaml.MappingNode):
            seen: dict[tuple, int] = {}
            for key, value in reversed(node.value):
                label = key.value if isinstance(key, yaml.ScalarNode) else "?"
                stack.append((value, path + [label], False))
                stack.append((key, path + [label], False))
            for key, _ in node.value:
                if not isinstance(key, yaml.ScalarNode) or key.tag == _MERGE_TAG:
                    continue
                ident = (key.tag, key.value)
                line = key.start_mark.line + 1
                if ident in seen:
                    problems.append(f"{source}:{line} {_where(path + [key.value])}: duplicated key "
                                    f"'{_where([key.value])}' (first on line {seen[ident]}); YAML "
                                    "would keep only the last")
                else:
                    seen[ident] = line
        else:
            for i, item in reversed(list(enumerate(node.value))):
                stack.append((item, path + [i], False))
    total = size.get(id(root), 0)
    if not problems and total - unique > MAX_ALIAS_EXPANSION:
        problems.append(f"{source}:1 (yaml): aliases expand the study to {total} values, more than "
                        f"{MAX_ALIAS_EXPANSION} beyond the {unique} written")
    return problems


def _data_path(data: Any, loc: tuple) -> list[Any]:
    """The key path of a pydantic error location in the user's data.

    Drops the discriminator tags pydantic inserts for tagged unions (``scenarios.0.velocity_pulse``
    becomes ``scenarios.0``) and keeps a missing key's name.
    """
    path: list[Any] = []
    node = data
    for part in loc:
        if part == "[key]":
            break  # pydantic's marker of an error in the key itself: the key is the path
        if isinstance(node, dict) and part in node:
            path.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            path.append(part)
            node = node[part]
        elif isinstance(node, dict) and part in (node.get("kind"), node.get("distribution")):
            continue  # the tag of a union told apart by ``kind`` (``distribution``)
        elif isinstance(node, dict) and isinstance(part, str) and not part.startswith("function-"):
            path.append(part)
            node = None
        else:
            node = None
    return path


def _unwrap(hint: Any) -> Any:
    """A schema annotation without Annotated and Optional (a discriminated union stays)."""
    while True:
        origin = typing.get_origin(hint)
        if origin is Annotated:
            hint = typing.get_args(hint)[0]
        elif origin in (Union, types.UnionType):
            members = [a for a in typing.get_args(hint) if a is not type(None)]
            if len(members) != 1:
                return hint
            hint = members[0]
        else:
            return hint


def _kinds(hint: Any) -> dict[str, type[BaseModel]]:
    """The members of a union discriminated by ``kind``, by kind ({} for anything else)."""
    members = {}
    for member in typing.get_args(hint) if typing.get_origin(hint) in (Union, types.UnionType) else ():
        field = member.model_fields.get("kind") if isinstance(member, type) and issubclass(member, BaseModel) else None
        for kind in typing.get_args(field.annotation) if field is not None else ():
            members[kind] = member
    return members


def _schema_at(loc: tuple) -> Any:
    """The schema type at a pydantic error location (a model, a union of kinds, …; None when the
    location is not one of the schema's)."""
    hint: Any = StudyConfig
    for part in loc:
        hint = _unwrap(hint)
        kinds = _kinds(hint)
        if kinds:
            hint = kinds.get(part)  # pydantic puts the member's kind into the location
        elif isinstance(hint, type) and issubclass(hint, BaseModel):
            field = hint.model_fields.get(part)
            hint = None if field is None else field.annotation
        elif typing.get_origin(hint) in (dict, list):
            hint = typing.get_args(hint)[-1]  # the key's or index's value
        else:
            return None
        if hint is None:
            return None
    return _unwrap(hint)


def _quoted(text: str) -> list[str]:
    """The quoted values of a pydantic message part: ``'a', 'b' or 'c'`` -> a, b, c."""
    return re.findall(r"'([^']*)'", text)


def _message(error: dict) -> str:
    """An error's message for a user: pydantic's own, or for a key or a kind that is not the
    schema's, which it is and which are (with the closest as a suggestion)."""
    msg = error["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    kind, loc, ctx = error["type"], tuple(error["loc"]), error.get("ctx") or {}
    if kind == "extra_forbidden" and loc:
        model = _schema_at(loc[:-1])
        if isinstance(model, type) and issubclass(model, BaseModel):
            keys = list(model.model_fields)
            return (f"unknown key {loc[-1]!r}{did_you_mean(loc[-1], keys)}; the keys here are "
                    f"{', '.join(keys)}")
    elif kind == "union_tag_invalid":
        tags = _quoted(str(ctx.get("expected_tags", "")))
        return (f"unknown kind {ctx.get('tag')!r}{did_you_mean(ctx.get('tag'), tags)}; the kinds "
                f"are {', '.join(tags)}")
    elif kind == "union_tag_not_found":
        kinds = list(_kinds(_schema_at(loc)))
        if kinds:
            return f"needs a kind: one of {', '.join(kinds)}"
    elif kind == "literal_error" and isinstance(error.get("input"), str):
        return msg + did_you_mean(error["input"], _quoted(str(ctx.get("expected", ""))))
    return msg


def validate_study_dict(data: Any, source: str = "<study>", root: yaml.Node | None = None) -> StudyConfig:
    """Validate a study mapping (already parsed) and its sweep and limit paths.

    Raises
    ------
    StudyError
        One line per problem: ``source:line key.path: message``.
    """
    if not isinstance(data, dict):
        raise StudyError([f"{source}:1 (top level): a study must be a mapping of keys"])
    odd = [key for key in data if not isinstance(key, str)]
    if odd:
        raise StudyError([f"{source}:1 (top level): a study must be a mapping of keys (names); "
                          f"{odd[0]!r} is not a name"])
    try:
        config = StudyConfig.model_validate(data)
    except ValidationError as err:
        lines = []
        for error in err.errors():
            keys = _data_path(data, error["loc"])
            message = _message(error)
            if not keys and _KEYED.match(message):
                # Cross-field checks of the whole study name their key in the message.
                named, message = message.split(": ", 1)
                keys = [int(k) if k.isdigit() else k for k in named.split(".")]
            where = _where(keys)
            line = _node_line(root, keys)
            lines.append(f"{source}:{line or 1} {where}: {message}")
        raise StudyError(lines) from None
    _check_paths(config, source, root)
    return config


def apply_overrides(config: StudyConfig, values: dict[str, float]) -> StudyConfig:
    """The study with dotted-path values applied and re-validated (raises ValueError).

    Only the top-level sections the paths reach are dumped and validated again, each on its
    own; the study is copied with them in place and the study's own cross-section checks run
    on the whole. The sections the paths do not reach are the validated records they were
    (their checks passed when the study was loaded, and a section's checks see only the
    section). The result equals a re-validation of the whole dump (a test checks it on every
    shipped study's sweep points) at a fraction of the cost: a sweep applies this once per
    point. A path outside the study's keys, a section with a check of the study's own (its
    name, its controllers), or values the sections reject take the whole re-validation, so
    that what is raised names the study's keys exactly as a re-validation of the file does.
    """
    fields = type(config).model_fields
    sections = {path.split(".", 1)[0] for path in values}
    if sections <= fields.keys() and not sections & _STUDY_FIELD_CHECKED:
        data: dict[str, Any] = {}
        for name in sections:
            # A fresh dict of its own (set in place below); an absent optional section is left
            # out, as the whole dump leaves it out, so that the path creates it.
            data.update(config.model_dump(mode="json", include={name}))
        try:
            for path, value in values.items():
                assign_path(data, path, value)
            updated = {name: _section_adapter(name).validate_python(data[name])
                       for name in sections}
            # The study's own checks ("after" validators) run on the new record, which
            # pydantic validates as the instance it is, without re-validating its sections.
            # (Made of the fields alone: a copy would carry what the old record cached.)
            moved = StudyConfig.model_construct(
                _fields_set=config.model_fields_set | sections,
                **{name: updated.get(name, getattr(config, name)) for name in fields})
            return StudyConfig.model_validate(moved)
        except ValueError:  # (pydantic's ValidationError and PathError are ValueErrors)
            pass  # the whole re-validation below raises it, naming the study's keys
    data = config.model_dump(mode="json")
    for path, value in values.items():
        assign_path(data, path, value)
    return StudyConfig.model_validate(data)


def _study_field_checked() -> frozenset[str]:
    """Top-level sections that the study validates with checks of its own (field validators),
    which a section's validation alone would not run; every section if pydantic no longer
    tells (its decorator record is not public API), so that all take the whole re-validation."""
    decorators = getattr(StudyConfig, "__pydantic_decorators__", None)
    if decorators is None:
        return frozenset(StudyConfig.model_fields)
    return frozenset(name for decorator in decorators.field_validators.values()
                     for name in decorator.info.fields)


_STUDY_FIELD_CHECKED = _study_field_checked()


@functools.lru_cache(maxsize=None)
def _section_adapter(name: str) -> TypeAdapter:
    """The validator of one top-level section of the study (made once per section)."""
    return TypeAdapter(StudyConfig.model_fields[name].annotation)


def design_value(config: StudyConfig, path: str) -> float | None:
    """The study's own value at a dotted path (what a sweep, a design variable or a relative
    uncertainty starts from), or None when the path holds no number.

    The configuration holds every value the file gave or the schema defaulted; the robot's
    parameters left out of ``model.params`` are :class:`~workbench.params.BallbotParams`'s, and
    Bryson maxima left out are :class:`~workbench.control.bryson.BrysonMaxima`'s.
    """
    data = config.model_dump(mode="json")
    try:
        value = get_path(data, path)
    except (PathError, KeyError, IndexError, TypeError):
        value = None
    parts = path.split(".")
    if value is None and path.startswith("model.params.") and len(parts) == 3:
        value = getattr(config.model.ballbot_params(), parts[2], None)
    if value is None and len(parts) == 4 and parts[0] == "controllers" and parts[2] == "bryson":
        value = getattr(BrysonMaxima(), parts[3], None)
    if isinstance(value, bool):
        return None
    try:
        return float(value) if value is not None else None
    except (TypeError, ValueError):
        return None


def _values_to_check(spec, path: str) -> list[float]:
    """Every value a sweep component can give a path: the listed ones, or a range's ends (the
    schema's bounds are intervals, so the ends decide for everything between)."""
    if hasattr(spec, "ranges"):
        return list(dict.fromkeys(spec.ranges[path]))
    return list(dict.fromkeys(spec[path]))


def _sweep_size(sweep) -> int:
    """Number of sweep points, without building them (components combine as a product)."""
    if sweep is None:
        return 1
    sizes = []
    if sweep.grid:
        sizes += [len(values) for values in sweep.grid.values()]
    if sweep.zip:
        sizes.append(len(next(iter(sweep.zip.values()))))
    sizes += [spec.n for spec in (sweep.random, sweep.lhs) if spec is not None]
    return math.prod(sizes)


def _swept_paths(sweep) -> list[str]:
    if sweep is None:
        return []
    paths: list[str] = []
    for part in (sweep.grid, sweep.zip):
        paths += list(part or {})
    for spec in (sweep.random, sweep.lhs):
        if spec is not None:
            paths += list(spec.ranges)
    return paths


def _check_points(config: StudyConfig, points: Iterable[dict], source: str, root) -> None:
    """Every point of a sweep whose values combine (two or more paths, or sampled values)."""
    sweep = config.sweep
    if sweep is None or (len(_swept_paths(sweep)) < 2 and sweep.random is None and sweep.lhs is None):
        return  # one listed path: each of its values was checked on its own
    for i, point in enumerate(points):
        try:
            # (What a sweep's run does at each point; the error is the whole study's.)
            apply_overrides(config, point)
        except ValidationError as err:
            at_point = config.model_dump(mode="json")
            for path, value in point.items():
                at_point = set_path(at_point, path, value)
            first = err.errors()[0]
            where = _where(_data_path(at_point, first["loc"]))
            values = ", ".join(f"{p}={v!r}" for p, v in point.items())
            raise StudyError([
                f"{source}:{_node_line(root, ['sweep']) or 1} sweep: point {i} ({values}) makes the "
                f"study invalid: {where}: {_message(first)}"
            ]) from None


def _check_paths(config: StudyConfig, source: str, root) -> None:
    lines = []
    size = _sweep_size(config.sweep)
    if size > MAX_SWEEP_POINTS:
        raise StudyError([f"{source}:{_node_line(root, ['sweep']) or 1} sweep: {size} points is more "
                          f"than the {MAX_SWEEP_POINTS} allowed"])
    try:
        next(iter_sweep_points(config.sweep))  # a path in two components fails at once
    except ValueError as err:
        raise StudyError([f"{source}:{_node_line(root, ['sweep']) or 1} sweep: {err}"]) from None
    if config.sweep is not None:
        for part in ("grid", "zip", "random", "lhs"):
            spec = getattr(config.sweep, part)
            if spec is None:
                continue
            names = spec.ranges if hasattr(spec, "ranges") else spec
            for path in names:
                for value in _values_to_check(spec, path):
                    problem = _path_problem(config, path, value)
                    if problem:
                        keys = ["sweep", part] + (["ranges"] if hasattr(spec, "ranges") else []) + [path]
                        where = ".".join(keys)
                        lines.append(f"{source}:{_node_line(root, keys) or 1} {where}: {problem}")
                        break
    for i, limit in enumerate(config.limits):
        for value in limit.range:
            problem = _path_problem(config, limit.parameter, value)
            if problem:
                line = _node_line(root, ["limits", i, "parameter"]) or 1
                lines.append(f"{source}:{line} limits.{i}.parameter: {problem}")
                break
    lines += _design_section_problems(config, source, root)
    if lines:
        raise StudyError(lines)
    _check_points(config, iter_sweep_points(config.sweep), source, root)


def _representative(spec) -> list[float]:
    """Values of a distribution whose validity stands for its support: the ends of a bounded
    one, the centre of an unbounded one (whose far tails no schema bound can admit)."""
    kind = spec.distribution
    if kind in ("uniform", "truncated_normal"):
        return [spec.low, spec.high]
    return [spec.mean] if kind == "normal" else [spec.median]


def _design_section_problems(config: StudyConfig, source: str, root) -> list[str]:
    """Paths of ``optimize.variables``, ``uncertainty.parameters`` and ``sensitivity.ranges``:
    each must address a sweepable number that the study accepts at its values."""
    checks: list[tuple[list, str, list[float]]] = []
    if config.optimize is not None:
        for path, variable in config.optimize.variables.items():
            checks.append((["optimize", "variables", path], path, variable.values_to_check()))
    if config.sensitivity is not None:
        for path, bounds in config.sensitivity.ranges.items():
            checks.append((["sensitivity", "ranges", path], path, list(bounds)))
    lines = []
    if config.uncertainty is not None:
        for path, spec in config.uncertainty.parameters.items():
            keys = ["uncertainty", "parameters", path]
            values = _representative(spec)
            if spec.relative:
                base = design_value(config, path)
                if base is None:
                    line = _node_line(root, keys) or 1
                    lines.append(f"{source}:{line} {'.'.join(keys)}: relative: the study has no "
                                 f"number at {path} to scale")
                    continue
                values = [base * v for v in values]
            elif config.uncertainty.at == "sweep" and path in _swept_paths(config.sweep):
                line = _node_line(root, keys) or 1
                lines.append(f"{source}:{line} {'.'.join(keys)}: swept too, so an absolute "
                             "distribution would replace every swept value; use relative: true")
                continue
            checks.append((keys, path, values))
    quantities = []
    if config.optimize is not None:
        quantities += [(["optimize", "objectives", i], q) for i, q in enumerate(config.optimize.objectives)]
        quantities += [(["optimize", "constraints", i], q) for i, q in enumerate(config.optimize.constraints)]
    if config.sensitivity is not None:
        quantities += [(["sensitivity", "metrics", i], q) for i, q in enumerate(config.sensitivity.metrics)]
    for keys, q in quantities:
        if q.parameter is not None and design_value(config, q.parameter) is None:
            where = ".".join(map(str, keys)) + ".parameter"
            lines.append(f"{source}:{_node_line(root, keys) or 1} {where}: {q.parameter!r} holds "
                         "no number in this study")
    for keys, path, values in checks:
        for value in dict.fromkeys(values):
            problem = _path_problem(config, path, value)
            if problem:
                lines.append(f"{source}:{_node_line(root, keys) or 1} {'.'.join(keys)}: {problem}")
                break
    return lines


SWEEPABLE_SECTIONS = ("model", "controllers", "scenarios", "timing", "sensors", "estimator")


def _path_problem(config: StudyConfig, path: str, value: float) -> str | None:
    parts = path.split(".")
    if parts[0] not in SWEEPABLE_SECTIONS:
        return (f"a swept path must start with {', '.join(f'{name}.' for name in SWEEPABLE_SECTIONS)}"
                f"{did_you_mean(parts[0], SWEEPABLE_SECTIONS)}")
    if parts[0] == "controllers" and len(parts) > 1 and parts[1] not in config.controllers:
        # Setting it would make a controller without a kind, which the schema reports as a
        # union it cannot tell apart.
        known = list(config.controllers)
        return (f"unknown controller {parts[1]!r}{did_you_mean(parts[1], known)}; the study's "
                f"controllers are {', '.join(known)}")
    try:
        data = set_path(config.model_dump(mode="json"), path, value)
        StudyConfig.model_validate(data)
    except PathError as err:
        return str(err)
    except ValidationError as err:
        first = err.errors()[0]
        return (f"setting it to {value!r} makes the study invalid: {_message(first)} "
                f"(at {_where(_data_path(data, first['loc']))})")
    return None


def load_study(path: str | Path) -> StudyConfig:
    """Read and validate a study file.

    Raises
    ------
    StudyError
        If the file is missing, is not YAML, or does not validate; each line names the file, the
        line and the key path.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise StudyError([f"{source}:1 (file): cannot read: {err}"]) from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        problems = _node_problems(root, source)
        if problems:
            raise StudyError(problems)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise StudyError([f"{source}:{line} (yaml): {problem}"]) from None
    except RecursionError:
        # The YAML composer recurses once per nesting level.
        raise StudyError([f"{source}:1 (yaml): nested too deeply to read"]) from None
    return validate_study_dict(data, source, root)
