"""Field layouts: the paper's map, YAML files and seeded random fields (generators:
:mod:`rsac_rl.envs.generators`).

A layout is static geometry: the field size and a set of axis-aligned rectangular obstacles, each given
by its lower-left corner, width and height ``(x, y, w, h)`` in field units. Per-episode state (robot and
moving-obstacle positions) lives in :class:`~rsac_rl.envs.FieldEnv`, never here.

A real field (GeoJSON, or a YAML layout with ``boundary`` / ``polygons`` / ``circles``; :mod:`rsac_rl.fields`)
is a layout with its :class:`~rsac_rl.fields.Field` attached: its ``obstacles`` are then the obstacles'
bounding boxes (polygons, rectangles, circles, in that order), what the env reports as ``obstacles``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch
import yaml

from rsac_rl import paper
from rsac_rl.envs.generators import GENERATORS, generate
from rsac_rl.fields import Field, field_from_layout, read_field
from rsac_rl.fields.generators import FIELD_GENERATORS, generated_field, parse_generated

#: YAML keys that make a layout a real field (read by :func:`rsac_rl.fields.field_from_layout`).
FIELD_KEYS = ("boundary", "polygons", "circles", "contain_body", "name")


@dataclass(frozen=True)
class Layout:
    """A rectangular field with rectangular obstacles.

    Attributes:
        width, height: field size; the robot's centre stays in ``[0, width] x [0, height]``.
        obstacles: ``K`` tuples ``(x, y, w, h)``, lower-left corner and size (``w, h > 0``).
        name: where the layout came from (``"paper"``, a file path, ``"random:<seed>"``).
        field: the real field this layout stands for (None: the rectangles are the whole geometry).
    """

    width: float
    height: float
    obstacles: tuple[tuple[float, float, float, float], ...]
    name: str = "custom"
    field: Field | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width > 0):
            raise ValueError(f"layout width must be a positive number, got {self.width!r}")
        if not (math.isfinite(self.height) and self.height > 0):
            raise ValueError(f"layout height must be a positive number, got {self.height!r}")
        for i, ob in enumerate(self.obstacles):
            if len(ob) != 4:
                raise ValueError(f"layout obstacle {i} must be [x, y, w, h], got {list(ob)!r}")
            x, y, w, h = ob
            if not all(math.isfinite(v) for v in ob):
                raise ValueError(f"layout obstacle {i} has a non-finite value: {list(ob)!r}")
            if w <= 0 or h <= 0:
                raise ValueError(f"layout obstacle {i} must have positive width and height, got {list(ob)!r}")

    @property
    def num_obstacles(self) -> int:
        """``K``, the number of obstacles."""
        return len(self.obstacles)

    def obstacle_tensor(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """Obstacles as a ``[K, 4]`` tensor ``(x, y, w, h)``."""
        return torch.tensor(self.obstacles, dtype=dtype).reshape(-1, 4)

    def to_yaml(self, path: str | Path) -> None:
        """Write the layout in the format :func:`load_layout` reads (rectangle layouts only: a real field's
        bounding boxes are not its geometry)."""
        if self.field is not None:
            raise ValueError(f"layout {self.name!r} is a real field: write its source file, not its bounding boxes")
        data = {"width": self.width, "height": self.height, "obstacles": [list(o) for o in self.obstacles]}
        Path(path).write_text(yaml.safe_dump(data, sort_keys=False))


def paper_layout() -> Layout:
    """The paper's 600 x 600 field with the eight Table 2 obstacles."""
    obs = tuple(tuple(float(v) for v in o) for o in paper.OBSTACLES)
    return Layout(*paper.FIELD_SIZE, obstacles=obs, name="paper")  # type: ignore[arg-type]


def field_bounding_boxes(field: Field) -> tuple[tuple[float, float, float, float], ...]:
    """``(x, y, w, h)`` bounding boxes of ``field``'s obstacles: polygons, rectangles, then circles."""
    boxes = []
    for ring in field.polygons:
        xs, ys = [p[0] for p in ring], [p[1] for p in ring]
        boxes.append((min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)))
    boxes += [tuple(r) for r in field.rectangles]
    boxes += [(cx - r, cy - r, 2 * r, 2 * r) for cx, cy, r in field.discs]
    return tuple(tuple(float(v) for v in b) for b in boxes)  # type: ignore[misc]


def layout_from_field(field: Field) -> Layout:
    """The layout of a real field: its bounding box, its obstacles' bounding boxes and the field itself."""
    return Layout(field.width, field.height, field_bounding_boxes(field), name=field.name, field=field)


def layout_from_yaml(path: str | Path) -> Layout:
    """Read ``width``, ``height`` and ``obstacles: [[x, y, w, h], ...]`` from a YAML file; a file with any of
    :data:`FIELD_KEYS` is a real field (:func:`rsac_rl.fields.read_field`, errors as one-line ``FieldError``).

    Raises:
        ValueError: the file is missing, unreadable or malformed (the message names the file and the key).
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"env.layout: layout file {str(p)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"env.layout: cannot read layout file {str(p)!r}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"env.layout: {str(p)!r} must be a mapping with width, height, obstacles")
    if any(k in data for k in FIELD_KEYS):
        return layout_from_field(field_from_layout(data, str(p)))
    missing = [k for k in ("width", "height", "obstacles") if k not in data]
    if missing:
        raise ValueError(f"env.layout: {str(p)!r} lacks key(s) {missing}")
    obstacles = data["obstacles"] or []
    if not isinstance(obstacles, list) or not all(isinstance(o, list | tuple) for o in obstacles):
        raise ValueError(f"env.layout: {str(p)!r}: obstacles must be a list of [x, y, w, h]")
    try:
        obs = tuple(tuple(float(v) for v in o) for o in obstacles)
        width, height = float(data["width"]), float(data["height"])
    except (TypeError, ValueError):
        raise ValueError(f"env.layout: {str(p)!r}: width, height and obstacles must be numbers") from None
    try:
        return Layout(width, height, obs, name=str(p))  # type: ignore[arg-type]
    except ValueError as e:
        raise ValueError(f"env.layout: {str(p)!r}: {e}") from None


@dataclass(frozen=True)
class RandomLayoutSpec:
    """How :func:`random_layout` draws a field.

    Attributes:
        width, height: field size.
        num_obstacles: rectangles per field.
        min_size, max_size: side lengths are drawn uniformly in ``[min_size, max_size]``.
        keep_free: points (e.g. a fixed start or target) no obstacle may cover, with ``free_margin`` around.
        generator: how the rectangles are placed, one of :data:`~rsac_rl.envs.generators.GENERATORS`:
            ``rects`` (the training generator: independent, may overlap), ``touching``, ``overlapping``,
            ``compound`` (see :mod:`rsac_rl.envs.generators`); a real-field generator
            (:data:`~rsac_rl.fields.generators.FIELD_GENERATORS`) is drawn by
            :class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv`, not here.
        field_slots, slot_lifetime: real-field generators only (:class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv`).
    """

    width: float = 600.0
    height: float = 600.0
    num_obstacles: int = 8
    min_size: float = 30.0
    max_size: float = 120.0
    keep_free: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    free_margin: float = 10.0
    generator: str = "rects"
    field_slots: int = 16
    slot_lifetime: int = 0

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS + FIELD_GENERATORS:
            names = ", ".join(GENERATORS + FIELD_GENERATORS)
            raise ValueError(f"env.random_layout.generator must be one of {names}, got {self.generator!r}")
        if self.num_obstacles < 0:
            raise ValueError(f"env.random_layout.num_obstacles must be >= 0, got {self.num_obstacles}")
        if not 0 < self.min_size <= self.max_size:
            raise ValueError(
                f"env.random_layout sizes need 0 < min_size <= max_size, got {self.min_size}, {self.max_size}"
            )
        if self.max_size >= min(self.width, self.height):
            raise ValueError(f"env.random_layout.max_size {self.max_size} must be smaller than the field")


@lru_cache(maxsize=65536)
def random_layout(seed: int, spec: RandomLayoutSpec = RandomLayoutSpec()) -> Layout:
    """The field numbered ``seed``: the same seed always gives the same obstacles (cached).

    ``spec.generator`` places the rectangles (``rects``: here, independent rectangles that may overlap; the
    others: :func:`rsac_rl.envs.generators.generate`, each from its own seed stream). No obstacle covers a
    ``spec.keep_free`` point. Training and held-out fields are told apart only by their seed ranges (see
    ``env.layout_seeds``).
    """
    if spec.generator != "rects":
        return Layout(spec.width, spec.height, generate(spec.generator, seed, spec), name=f"{spec.generator}:{seed}")
    g = torch.Generator().manual_seed(int(seed))
    obs: list[tuple[float, float, float, float]] = []
    free = torch.tensor(spec.keep_free, dtype=torch.float64).reshape(-1, 2)
    while len(obs) < spec.num_obstacles:
        wh = spec.min_size + (spec.max_size - spec.min_size) * torch.rand(2, generator=g, dtype=torch.float64)
        xy = torch.rand(2, generator=g, dtype=torch.float64) * (
            torch.tensor([spec.width, spec.height], dtype=torch.float64) - wh
        )
        lo, hi = xy - spec.free_margin, xy + wh + spec.free_margin
        if len(free) and ((free > lo) & (free < hi)).all(-1).any():
            continue
        obs.append(tuple(round(float(v), 3) for v in (*xy, *wh)))  # type: ignore[arg-type]
    return Layout(spec.width, spec.height, tuple(obs), name=f"random:{seed}")


def random_spec_dict(random_layout: RandomLayoutSpec | Mapping[str, Any] | None) -> dict[str, Any]:
    """``env.random_layout`` as a plain dict (a spec, a mapping or None)."""
    if isinstance(random_layout, RandomLayoutSpec):
        return asdict(random_layout)
    return dict(random_layout or {})


def draws_generated_fields(layout: Any, random_layout: RandomLayoutSpec | Mapping[str, Any] | None) -> bool:
    """Whether an env of ``layout`` / ``random_layout`` draws generated real fields (``layout="random"`` with a
    real-field generator: :class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv`)."""
    return layout == "random" and random_spec_dict(random_layout).get("generator") in FIELD_GENERATORS


def load_layout(spec: str | Path | Layout | Field | None) -> Layout:
    """``"paper"`` (or None), a :class:`Layout`, a :class:`~rsac_rl.fields.Field`, a generated field's name
    ``"KIND:SEED"`` (``polygons``, ``orchard``, ``farmyard``: :func:`rsac_rl.fields.generators.generated_field`)
    or the path of a YAML, GeoJSON (``.geojson`` / ``.json``), shapefile or GeoPackage file."""
    if spec is None or isinstance(spec, str) and spec == "paper":
        return paper_layout()
    if isinstance(spec, Layout):
        return spec
    if isinstance(spec, Field):
        return layout_from_field(spec)
    named = parse_generated(spec)
    if named is not None:  # "orchard:12": a generated real field
        return layout_from_field(generated_field(*named))
    if isinstance(spec, str | Path):
        if Path(spec).suffix.lower() in (".yaml", ".yml", ""):
            return layout_from_yaml(spec)
        return layout_from_field(read_field(spec))
    raise ValueError(f"env.layout must be 'paper', 'random', a YAML or GeoJSON path, got {spec!r}")


def as_point(value: Sequence[float] | str | None, name: str) -> tuple[float, float] | None:
    """Parse a fixed point ``[x, y]``; ``"random"`` gives None. Raises ValueError naming ``name``."""
    if value is None or (isinstance(value, str) and value == "random"):
        return None
    try:
        pt = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be [x, y] or 'random', got {value!r}") from None
    if len(pt) != 2 or not all(math.isfinite(v) for v in pt):
        raise ValueError(f"{name} must be [x, y] or 'random', got {value!r}")
    return pt  # type: ignore[return-value]
