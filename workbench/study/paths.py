"""Dotted paths into a study's configuration, e.g. ``model.params.body_mass``.

Path grammar: dot-separated keys into nested mappings; inside ``scenarios`` the next part is an
index (``scenarios.0.pitch_deg``) or a scenario kind that occurs once
(``scenarios.initial_tilt.pitch_deg``). Setting a path creates missing mappings (so
``controllers.lqr.bryson.pitch_deg`` works when the file gave no ``bryson``); whether the result
is a valid study is decided by re-validating it against the schema.
"""

from __future__ import annotations

import difflib
from typing import Any

__all__ = ["set_path", "assign_path", "get_path", "PathError", "did_you_mean"]


class PathError(ValueError):
    """A dotted path does not address anything in the configuration."""


def did_you_mean(word: str, choices) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices`` to a misspelled ``word``, or ``""``
    when none is close: difflib's ratio >= 0.6, or else the one choice that is ``word`` with a
    unit suffix (``rate`` -> ``rate_rad_s``)."""
    word, choices = str(word), [str(c) for c in choices]
    near = difflib.get_close_matches(word, choices, n=1)
    if not near:
        near = [c for c in choices if c.startswith(word + "_")]
    return f" (did you mean {near[0]!r}?)" if len(near) == 1 else ""


def _step(node: Any, part: str, path: str, create: bool):
    if isinstance(node, list):
        if part.isdigit():
            index = int(part)
            if index >= len(node):
                raise PathError(f"{path}: index {index} out of range (there are {len(node)})")
            return index
        kinds = [item.get("kind") if isinstance(item, dict) else None for item in node]
        matches = [i for i, kind in enumerate(kinds) if kind == part]
        if len(matches) != 1:
            have = ", ".join(f"{i}: {kind}" for i, kind in enumerate(kinds)) or "none"
            raise PathError(
                f"{path}: {part!r} must be an index or a kind that occurs exactly once "
                f"(found {len(matches)}){did_you_mean(part, [k for k in kinds if k])}; "
                f"the list has {have}"
            )
        return matches[0]
    if isinstance(node, dict):
        if part not in node or node[part] is None:
            if not create:
                raise PathError(f"{path}: no key {part!r}{did_you_mean(part, node)}; have "
                                f"{', '.join(map(str, node)) or 'none'}")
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
    """A copy of config with the value at path replaced (raises PathError).

    Only the mappings and lists along the path are copied; the branches off it are ``config``'s
    own (a sweep's validation sets the points of a 10 000-case study one by one, and a deep copy
    of the whole study per path took most of that). ``config`` itself is never changed; change
    the result only along the path, or use :func:`assign_path` on a fresh dump.
    """
    out = _shallow(config)
    _put(out, path, value, copy_along=True)
    return out


def assign_path(config: dict, path: str, value: Any) -> None:
    """Replace the value at a dotted path of ``config`` in place (raises PathError); for a
    caller that owns ``config`` (a fresh dump), where :func:`set_path`'s copy would be waste."""
    _put(config, path, value, copy_along=False)


def _shallow(node: Any) -> Any:
    return list(node) if isinstance(node, list) else dict(node) if isinstance(node, dict) else node


def _put(root: Any, path: str, value: Any, copy_along: bool) -> None:
    """Set ``value`` at ``path`` under ``root``, replacing each container on the way by a shallow
    copy of it first when ``copy_along`` (a created mapping is new: nothing to copy)."""
    if not path or any(not part for part in path.split(".")):
        raise PathError(f"{path!r}: not a dotted path")
    node: Any = root
    parts = path.split(".")
    for part in parts[:-1]:
        key = _step(node, part, path, create=True)
        if copy_along:
            node[key] = _shallow(node[key])
        node = node[key]
    last = parts[-1]
    if isinstance(node, list):
        node[_step(node, last, path, create=False)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise PathError(f"{path}: cannot set {last!r} inside a {type(node).__name__}")
