"""Field generators other than the training one: touching walls, overlapping blobs, L- and U-shaped compounds.

Every generator turns ``(seed, spec)`` (:class:`~rsac_rl.envs.layouts.RandomLayoutSpec`) into exactly
``spec.num_obstacles`` axis-aligned rectangles ``(x, y, w, h)`` inside the field, none covering a
``spec.keep_free`` point (with ``spec.free_margin`` around it). :func:`~rsac_rl.envs.layouts.random_layout`
dispatches on ``spec.generator``:

* ``rects`` (the training generator, in :mod:`rsac_rl.envs.layouts`): independent rectangles that may overlap.
* ``touching``: clusters of 2-4 rectangles, each flush against another one of its cluster (a shared edge
  piece, no gap: a wall), rectangles not overlapping; some clusters start a narrow gap (2-6 units) from
  an earlier rectangle.
* ``overlapping``: blobs of 2-4 rectangles, each overlapping (a positive area) and sticking out of another
  one of its blob.
* ``compound``: L shapes (2 rectangles) and U shapes (3 rectangles) of bars ``t`` thick, the bars flush
  (no overlap); ``num_obstacles`` counts rectangles (one plain rectangle only when it is 1).

Sides are drawn in ``[min_size, max_size]`` (compound bars are ``min_size / 4 .. min_size / 2`` thick).
All coordinates lie on a grid of ``1/8`` unit, exactly representable in float32, so touching edges stay
exactly touching in the env's float32 tensors. Each generator draws from its own stream
(``random.Random`` seeded by a hash of the generator's name and the seed): the same seed always gives the
same field, and seed ``s`` of one generator has nothing to do with seed ``s`` of another.
"""

from __future__ import annotations

import hashlib
import math
import random
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rsac_rl.envs.layouts import RandomLayoutSpec

__all__ = ["GENERATORS", "generate", "l_shape", "u_shape"]

Rect = tuple[float, float, float, float]

#: Every ``env.random_layout.generator`` name; ``rects`` is the training generator (the default).
GENERATORS = ("rects", "touching", "overlapping", "compound")

#: Coordinate grid (exact in float32 for fields up to 2**20 units).
_Q = 0.125
#: Attempts at placing one piece under the strict rule (no overlap / separated compounds) before relaxing it.
_STRICT = 200
#: Attempts in all before giving up on a field.
_MAX_ATTEMPTS = 20000


def _snap(v: float) -> float:
    return round(v / _Q) * _Q


def _stream(name: str, seed: int) -> random.Random:
    """The generator ``name``'s own random stream for ``seed``."""
    digest = hashlib.sha256(f"rsac_rl.field_generator.{name}:{int(seed)}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "little"))


def _side(rng: random.Random, spec: RandomLayoutSpec) -> float:
    """A side length on the grid in ``[min_size, max_size]`` (when the grid has a point there)."""
    lo, hi = math.ceil(spec.min_size / _Q) * _Q, math.floor(spec.max_size / _Q) * _Q
    if lo > hi:
        return _snap(rng.uniform(spec.min_size, spec.max_size))
    return _snap(rng.uniform(lo, hi))


def _inside_field(r: Rect, spec: RandomLayoutSpec) -> bool:
    x, y, w, h = r
    return x >= 0 and y >= 0 and x + w <= spec.width and y + h <= spec.height


def _keeps_free(r: Rect, spec: RandomLayoutSpec) -> bool:
    """No ``keep_free`` point lies strictly inside ``r`` grown by ``free_margin``."""
    x, y, w, h = r
    m = spec.free_margin
    return not any(x - m < px < x + w + m and y - m < py < y + h + m for px, py in spec.keep_free)


def _overlap(a: Rect, b: Rect, gap: float = 0.0) -> bool:
    """Whether the open interiors of ``a`` and ``b``, each grown by ``gap``, intersect."""
    return (
        a[0] - gap < b[0] + b[2] + gap
        and b[0] - gap < a[0] + a[2] + gap
        and a[1] - gap < b[1] + b[3] + gap
        and b[1] - gap < a[1] + a[3] + gap
    )


def _contains(a: Rect, b: Rect) -> bool:
    """Whether ``a`` covers ``b``."""
    return a[0] <= b[0] and a[1] <= b[1] and a[0] + a[2] >= b[0] + b[2] and a[1] + a[3] >= b[1] + b[3]


def _free_rect(rng: random.Random, spec: RandomLayoutSpec) -> Rect:
    """A rectangle anywhere in the field (sides in ``[min_size, max_size]``)."""
    w, h = _side(rng, spec), _side(rng, spec)
    return (_snap(rng.uniform(0, spec.width - w)), _snap(rng.uniform(0, spec.height - h)), w, h)


def _beside(rng: random.Random, a: Rect, w: float, h: float, gap: float, share: float) -> Rect:
    """A ``w x h`` rectangle on a random side of ``a``, ``gap`` away from it, their extents along that side
    sharing at least ``share`` of the shorter one."""
    side = rng.randrange(4)
    ax, ay, aw, ah = a
    if side < 2:  # left / right of a: slide along y
        lap = share * min(h, ah)
        y = _snap(rng.uniform(ay - h + lap, ay + ah - lap))
        x = ax - w - gap if side == 0 else ax + aw + gap
        return (_snap(x), y, w, h)
    lap = share * min(w, aw)
    x = _snap(rng.uniform(ax - w + lap, ax + aw - lap))
    y = ay - h - gap if side == 2 else ay + ah + gap
    return (x, _snap(y), w, h)


def _cluster_sizes(rng: random.Random, k: int, lo: int = 2, hi: int = 4) -> list[int]:
    """``k`` split into parts of ``lo .. hi`` (one part of ``k`` when ``k < lo``)."""
    sizes: list[int] = []
    while k > 0:
        n = k if k <= hi and (k < 2 * lo or rng.random() < 0.3) else rng.randint(lo, min(hi, k - lo))
        sizes.append(n)
        k -= n
    return sizes


Proposal = Callable[[random.Random, list[Rect], list[Rect], bool], Rect | None]


def _grow(rng: random.Random, spec: RandomLayoutSpec, sizes: list[int], propose: Proposal) -> list[Rect]:
    """Clusters of ``sizes`` rectangles, each drawn by ``propose(rng, placed, cluster, strict)`` (None: retry)
    until it fits the field and keeps ``keep_free`` free. A cluster that cannot grow is drawn again."""
    placed: list[Rect] = []
    attempts = 0
    for size in sizes:
        cluster: list[Rect] = []
        tries = 0
        while len(cluster) < size:
            attempts += 1
            tries += 1
            if attempts > _MAX_ATTEMPTS:
                raise RuntimeError(f"env.random_layout: cannot place {spec.num_obstacles} obstacles ({spec})")
            if tries > 4 * _STRICT and cluster:  # start this cluster again
                cluster, tries = [], 0
            r = propose(rng, placed, cluster, tries <= _STRICT)
            if r is not None and _inside_field(r, spec) and _keeps_free(r, spec):
                cluster.append(r)
        placed.extend(cluster)
    return placed


def _touching(rng: random.Random, spec: RandomLayoutSpec) -> list[Rect]:
    def propose(rng: random.Random, placed: list[Rect], cluster: list[Rect], strict: bool) -> Rect | None:
        w, h = _side(rng, spec), _side(rng, spec)
        if cluster:  # flush against a rectangle of this cluster
            r = _beside(rng, rng.choice(cluster), w, h, 0.0, 0.25)
        elif placed and rng.random() < 0.5:  # a narrow gap from an earlier rectangle
            r = _beside(rng, rng.choice(placed), w, h, _snap(rng.uniform(2.0, 6.0)), 0.25)
        else:
            r = _free_rect(rng, spec)
        if strict and any(_overlap(r, o) for o in placed + cluster):
            return None
        return r

    return _grow(rng, spec, _cluster_sizes(rng, spec.num_obstacles), propose)


def _overlapping(rng: random.Random, spec: RandomLayoutSpec) -> list[Rect]:
    def propose(rng: random.Random, placed: list[Rect], cluster: list[Rect], strict: bool) -> Rect | None:
        if not cluster:
            return _free_rect(rng, spec)
        a = rng.choice(cluster)
        w, h = _side(rng, spec), _side(rng, spec)
        lap_x, lap_y = rng.uniform(0.25, 0.75) * min(w, a[2]), rng.uniform(0.25, 0.75) * min(h, a[3])
        x = a[0] - w + lap_x if rng.random() < 0.5 else a[0] + a[2] - lap_x
        y = a[1] - h + lap_y if rng.random() < 0.5 else a[1] + a[3] - lap_y
        r = (_snap(x), _snap(y), w, h)
        if any(_contains(o, r) or _contains(r, o) for o in cluster):
            return None
        return r

    return _grow(rng, spec, _cluster_sizes(rng, spec.num_obstacles), propose)


def l_shape(x: float, y: float, a: float, b: float, t: float, flip_x: bool, flip_y: bool) -> list[Rect]:
    """An L in the box ``[x, x + a] x [y, y + b]``: a bar ``a x t`` along the bottom and one ``t x (b - t)``
    up the left side, flush; ``flip_x`` / ``flip_y`` mirror it (the corner goes right / up)."""
    parts = [(0.0, 0.0, a, t), (0.0, t, t, b - t)]
    return _place(parts, x, y, a, b, flip_x, flip_y, False)


def u_shape(x: float, y: float, a: float, b: float, t: float, flip: bool, turn: bool) -> list[Rect]:
    """A U of extent ``a`` (across) by ``b`` (deep): a base ``a x t`` and two arms ``t x (b - t)`` at its ends,
    flush, open upwards; ``flip`` opens it downwards, ``turn`` swaps the axes (open to the right, or left
    with ``flip``); its box is ``[x, x + a] x [y, y + b]`` (``[x, x + b] x [y, y + a]`` turned)."""
    parts = [(0.0, 0.0, a, t), (0.0, t, t, b - t), (a - t, t, t, b - t)]
    return _place(parts, x, y, a, b, False, flip, turn)


def _place(parts: list[Rect], x: float, y: float, a: float, b: float, fx: bool, fy: bool, turn: bool) -> list[Rect]:
    """Mirror (``fx``, ``fy``) then transpose (``turn``) pieces in the local box ``a x b``; shift by ``(x, y)``."""
    out = []
    for px, py, pw, ph in parts:
        px = a - px - pw if fx else px
        py = b - py - ph if fy else py
        if turn:
            px, py, pw, ph = py, px, ph, pw
        out.append((x + px, y + py, pw, ph))
    return out


def _compound(rng: random.Random, spec: RandomLayoutSpec) -> list[Rect]:
    k = spec.num_obstacles
    sizes: list[int] = []
    while k > 0:
        n = k if k <= 3 else 2 if k == 4 else rng.choice((2, 3))
        sizes.append(n)
        k -= n
    tmin, tmax = max(_Q, spec.min_size / 4), max(_Q, spec.min_size / 2)
    boxes: list[Rect] = []  # the bounding box of each compound placed
    placed: list[Rect] = []
    attempts = 0
    for n in sizes:
        tries = 0
        while True:
            attempts += 1
            tries += 1
            if attempts > _MAX_ATTEMPTS:
                raise RuntimeError(f"env.random_layout: cannot place {spec.num_obstacles} obstacles ({spec})")
            t = _snap(rng.uniform(tmin, tmax))
            a, b = _side(rng, spec), _side(rng, spec)
            if n == 3:
                a = max(a, _snap(3 * t))  # the opening is at least t wide
            turn = n == 3 and rng.random() < 0.5
            bw, bh = (b, a) if turn else (a, b)
            x, y = _snap(rng.uniform(0, spec.width - bw)), _snap(rng.uniform(0, spec.height - bh))
            if n == 1:
                parts = [(x, y, bw, bh)]
            elif n == 2:
                parts = l_shape(x, y, a, b, t, rng.random() < 0.5, rng.random() < 0.5)
            else:
                parts = u_shape(x, y, a, b, t, rng.random() < 0.5, turn)
            box = (x, y, bw, bh)
            if tries <= _STRICT and any(_overlap(box, o, gap=1.0) for o in boxes):
                continue
            if all(_inside_field(p, spec) and _keeps_free(p, spec) for p in parts):
                break
        boxes.append(box)
        placed.extend(parts)
    return placed


_BUILDERS: dict[str, Callable[[random.Random, RandomLayoutSpec], list[Rect]]] = {
    "touching": _touching,
    "overlapping": _overlapping,
    "compound": _compound,
}


def generate(name: str, seed: int, spec: RandomLayoutSpec) -> tuple[Rect, ...]:
    """The ``spec.num_obstacles`` rectangles of field ``seed`` of generator ``name`` (not ``rects``, which
    :func:`~rsac_rl.envs.layouts.random_layout` draws itself).

    Raises:
        ValueError: ``name`` is not a generator of this module.
        RuntimeError: the rectangles cannot be placed (a field far too small or crowded for the sizes).
    """
    if name not in _BUILDERS:
        raise ValueError(f"env.random_layout.generator must be one of {', '.join(GENERATORS)}, got {name!r}")
    rects = _BUILDERS[name](_stream(name, seed), spec)
    return tuple((float(x), float(y), float(w), float(h)) for x, y, w, h in rects)
