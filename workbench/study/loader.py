"""Loading study files: YAML (safe_load) → validated StudyConfig, errors with file:line key.path."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from workbench.study.paths import PathError, set_path
from workbench.study.schema import StudyConfig
from workbench.study.sweep import sweep_points

__all__ = ["StudyError", "load_study", "validate_study_dict", "apply_overrides"]

_KEYED = re.compile(r"^(limits|controllers|scenarios|sweep|model)(\.[A-Za-z0-9_]+)+: ")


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


def _data_path(data: Any, loc: tuple) -> list[Any]:
    """The key path of a pydantic error location in the user's data.

    Drops the discriminator tags pydantic inserts for tagged unions (``scenarios.0.velocity_pulse``
    becomes ``scenarios.0``) and keeps a missing key's name.
    """
    path: list[Any] = []
    node = data
    for part in loc:
        if isinstance(node, dict) and part in node:
            path.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            path.append(part)
            node = node[part]
        elif isinstance(node, dict) and part == node.get("kind"):
            continue
        elif isinstance(node, dict) and isinstance(part, str) and not part.startswith("function-"):
            path.append(part)
            node = None
        else:
            node = None
    return path


def _message(error: dict) -> str:
    msg = error["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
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
            where = ".".join(str(k) for k in keys) or "(top level)"
            line = _node_line(root, keys)
            lines.append(f"{source}:{line or 1} {where}: {message}")
        raise StudyError(lines) from None
    _check_paths(config, source, root)
    return config


def apply_overrides(config: StudyConfig, values: dict[str, float]) -> StudyConfig:
    """The study with dotted-path values applied and re-validated (raises ValueError)."""
    data = config.model_dump(mode="json")
    for path, value in values.items():
        data = set_path(data, path, value)
    return StudyConfig.model_validate(data)


def _values_to_check(spec, path: str) -> list[float]:
    """Every value a sweep component can give a path: the listed ones, or a range's ends (the
    schema's bounds are intervals, so the ends decide for everything between)."""
    if hasattr(spec, "ranges"):
        return list(dict.fromkeys(spec.ranges[path]))
    return list(dict.fromkeys(spec[path]))


def _check_paths(config: StudyConfig, source: str, root) -> None:
    lines = []
    try:
        points = sweep_points(config.sweep)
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
    if lines:
        raise StudyError(lines)
    if len(points) > 1_000_000:
        raise StudyError([f"{source}:{_node_line(root, ['sweep']) or 1} sweep: {len(points)} points is more than the 1 000 000 allowed"])


def _path_problem(config: StudyConfig, path: str, value: float) -> str | None:
    if not (path.startswith("model.") or path.startswith("controllers.") or path.startswith("scenarios.")):
        return "a swept path must start with model., controllers. or scenarios."
    try:
        apply_overrides(config, {path: value})
    except PathError as err:
        return str(err)
    except ValidationError as err:
        first = err.errors()[0]
        return f"setting it to {value!r} makes the study invalid: {_message(first)} (at {'.'.join(map(str, first['loc']))})"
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
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise StudyError([f"{source}:{line} (yaml): {problem}"]) from None
    return validate_study_dict(data, source, root)
