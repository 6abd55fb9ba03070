"""Read a field from a YAML layout: today's ``width``, ``height``, ``obstacles`` plus polygons and circles.

Keys (local metres, all optional but a field needs ``boundary`` or ``width`` and ``height``):

``width``, ``height``
    the field ``[0, width] x [0, height]`` when there is no ``boundary``; with one, they must equal its
    bounding box (a check, so a stale value is caught).
``boundary: [[x, y], ...]``
    the boundary ring (non-convex allowed; its bounding box must start at ``(0, 0)``; closing vertex optional).
``obstacles: [[x, y, w, h], ...]``
    axis-aligned rectangles, lower-left corner and size (today's layouts, unchanged).
``polygons: [[[x, y], ...], ...]``
    obstacle rings (convex or not; closing vertex optional).
``circles: [[x, y, r], ...]``
    trees, poles: centre and radius.
``contain_body``
    keep the whole robot inside the boundary (default: true with a ``boundary``, false without, today's
    rule for the rectangle layouts).
``name``
    a label (default: the file's path).

Unknown keys are errors (a misspelt ``circle:`` is not silently ignored). :func:`field_from_layout` is what
:func:`rsac_rl.envs.layouts.layout_from_yaml` can call once the env steps polygon fields.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from rsac_rl.fields.model import Field
from rsac_rl.fields.validate import fail

__all__ = ["KEYS", "field_from_layout", "read_yaml_field"]

KEYS = ("width", "height", "boundary", "obstacles", "polygons", "circles", "contain_body", "name")


def read_yaml_field(path: str | Path) -> Field:
    """The field of a YAML layout file (see the module docstring).

    Raises:
        FieldError: one line naming the file: unreadable, not YAML, an unknown key, a malformed entry,
            an invalid ring, an obstacle outside the boundary.
    """
    p = Path(path)
    src = str(p)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as e:
        raise fail(src, f"cannot read the file ({e.strerror or e})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        raise fail(src, f"invalid YAML{where}: {getattr(e, 'problem', None) or e}") from None
    return field_from_layout(data, src)


def _list(data: Mapping[str, Any], key: str, source: str) -> list:
    """``data[key]`` as a list (missing or null: empty)."""
    v = data.get(key)
    if v is None:
        return []
    if not isinstance(v, list):
        raise fail(source, f"'{key}' must be a list, got {type(v).__name__}")
    return v


def _size(data: Mapping[str, Any], key: str, source: str) -> float:
    """A positive finite ``width`` / ``height``."""
    v = data.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise fail(source, f"'{key}' must be a number > 0, got {v!r}")
    return float(v)


def field_from_layout(data: Any, source: str = "<layout>") -> Field:
    """The :class:`Field` of a parsed YAML layout mapping (``source`` names it in errors).

    Raises:
        FieldError: see :func:`read_yaml_field`.
    """
    if not isinstance(data, Mapping):
        raise fail(source, "a layout must be a mapping with width/height or boundary, and obstacles")
    unknown = sorted(str(k) for k in data if k not in KEYS)
    if unknown:
        raise fail(source, f"unknown key(s) {', '.join(unknown)} (known: {', '.join(KEYS)})")
    boundary = _list(data, "boundary", source)
    for key, n in (("obstacles", 4), ("circles", 3)):
        for i, v in enumerate(_list(data, key, source)):
            if not isinstance(v, list) or len(v) != n:
                raise fail(source, f"{key}[{i}] must be a list of {n} numbers, got {v!r}")
    for i, ring in enumerate(_list(data, "polygons", source)):
        if not isinstance(ring, list) or not all(isinstance(p, list) and len(p) == 2 for p in ring):
            raise fail(source, f"polygons[{i}] must be a list of [x, y] vertices")
    if boundary and not all(isinstance(p, list) and len(p) == 2 for p in boundary):
        raise fail(source, "'boundary' must be a list of [x, y] vertices")
    contain = data.get("contain_body", bool(boundary))
    if not isinstance(contain, bool):
        raise fail(source, f"'contain_body' must be true or false, got {contain!r}")
    name = data.get("name", source)
    common = {
        "polygons": tuple(tuple(map(tuple, r)) for r in _list(data, "polygons", source)),
        "discs": tuple(tuple(c) for c in _list(data, "circles", source)),
        "rectangles": tuple(tuple(o) for o in _list(data, "obstacles", source)),
        "name": str(name) if name == source else f"{source} ({name})",
        "contain_body": contain,
    }
    if not boundary:
        w, h = _size(data, "width", source), _size(data, "height", source)
        ring = ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h))
        return Field(ring, **common)
    field = Field(tuple(map(tuple, boundary)), **common)
    for key, have in (("width", field.width), ("height", field.height)):
        if key in data and abs(_size(data, key, source) - have) > 1e-6 * max(have, 1.0):
            raise fail(source, f"'{key}' {data[key]!r} differs from the boundary's bounding box ({have:g})")
    return field
