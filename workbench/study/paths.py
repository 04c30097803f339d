"""Dotted paths into a study's configuration, e.g. ``model.params.body_mass``.

Path grammar: dot-separated keys into nested mappings; inside ``scenarios`` the next part is an
index (``scenarios.0.pitch_deg``) or a scenario kind that occurs once
(``scenarios.initial_tilt.pitch_deg``). Setting a path creates missing mappings (so
``controllers.lqr.bryson.pitch_deg`` works when the file gave no ``bryson``); whether the result
is a valid study is decided by re-validating it against the schema.
"""

from __future__ import annotations

import copy
from typing import Any

__all__ = ["set_path", "get_path", "PathError"]


class PathError(ValueError):
    """A dotted path does not address anything in the configuration."""


def _step(node: Any, part: str, path: str, create: bool):
    if isinstance(node, list):
        if part.isdigit():
            index = int(part)
            if index >= len(node):
                raise PathError(f"{path}: index {index} out of range (there are {len(node)})")
            return index
        matches = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("kind") == part]
        if len(matches) != 1:
            raise PathError(
                f"{path}: {part!r} must be an index or a kind that occurs exactly once "
                f"(found {len(matches)})"
            )
        return matches[0]
    if isinstance(node, dict):
        if part not in node or node[part] is None:
            if not create:
                raise PathError(f"{path}: no key {part!r}; have {', '.join(map(str, node)) or 'none'}")
            node[part] = {}
        return part
    raise PathError(f"{path}: cannot go into a {type(node).__name__} at {part!r}")


def get_path(config: dict, path: str) -> Any:
    """Value at a dotted path (raises PathError)."""
    node: Any = config
    for part in path.split("."):
        node = node[_step(node, part, path, create=False)]
    return node


def set_path(config: dict, path: str, value: Any) -> dict:
    """A deep copy of config with the value at path replaced."""
    if not path or any(not part for part in path.split(".")):
        raise PathError(f"{path!r}: not a dotted path")
    out = copy.deepcopy(config)
    node: Any = out
    parts = path.split(".")
    for part in parts[:-1]:
        node = node[_step(node, part, path, create=True)]
    last = parts[-1]
    if isinstance(node, list):
        node[_step(node, last, path, create=False)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise PathError(f"{path}: cannot set {last!r} inside a {type(node).__name__}")
    return out
