"""``rsac-plan``: the exact shortest path for one start and target, printed as one JSON object.

Examples::

    rsac-plan --target 500 500
    rsac-plan --start 10 10 --target 600 300 --layout my_field.yaml --radius 5 --clearance 2
    rsac-plan --target 500 500 --layout random:17 --goal-radius 10
    rsac-plan --layout conf/fields/farmyard.geojson --start 5 60 --target 80 10 --radius 0.5
    rsac-plan --layout conf/fields/farmyard.geojson --lonlat --start 5.625306 52.051867 --target 5.626372 52.051393

``length`` is the path to ``--goal-radius`` of the target (default 0: to the point). Both optima are
printed beside it, labelled: ``length_to_point`` (to the target point) and ``length_to_goal_disk`` (to the
disk of ``goal_disk_radius`` around it: ``--goal-radius`` if given, else ``env.goal_radius`` of
``conf/env/static.yaml``, the finish line of the robot and eval.json's ``optimal_path_length``), with
``optimal`` saying it in words: ``to the target point: 712.92, to the goal disk (goal_radius 5): 707.92``.

Two kinds of ``--layout``:

* rectangle layouts (``paper``, ``random:SEED``, a YAML file with only ``width``, ``height``,
  ``obstacles``): the rectangle planner (:mod:`rsac_rl.planning.visgraph`), output as before.
* real fields (:mod:`rsac_rl.fields`): a GeoJSON file (``.geojson`` / ``.json``; ``.shp`` / ``.gpkg`` /
  ``.fgb`` with pyogrio), a YAML file with ``boundary``, ``polygons``, ``circles`` or ``contain_body``, or
  a generated field ``polygons:SEED`` / ``orchard:SEED`` / ``farmyard:SEED``
  (:func:`rsac_rl.fields.generators.generate`, default robot radius 0.5 m): the polygon planner
  (:mod:`rsac_rl.planning.polygon_planner`). ``--start`` / ``--target`` are in the field's local metres,
  or with ``--lonlat`` lon/lat degrees (a map field only). The JSON then also has ``start_local``,
  ``target_local``, ``waypoints_local`` (metres; ``waypoints`` is in the frame the points were given in),
  ``frame``, ``crs`` and ``path``: the path as a GeoJSON LineString Feature, in lon/lat when the field has a
  CRS, else in local metres (``properties.frame`` says which).

Exit status: 0 a path was found; 1 no collision-free path exists (the JSON then has ``"ok": false`` and
``"length": null``); 2 bad arguments (a point outside the field or inside an obstacle, an unreadable or
invalid layout / field file, a negative radius...), with one line ``[rsac_rl] ERROR: ...`` on stderr. The
arguments and the layout file (a field file is read and validated) are checked before torch loads.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rsac_rl.cli.errors import OneLineParser, error_line

if TYPE_CHECKING:
    from rsac_rl.envs.layouts import Layout
    from rsac_rl.fields import Field

PROG = "rsac-plan"
#: Suffixes always read as real fields (:func:`rsac_rl.fields.read_field`).
FIELD_SUFFIXES = (".geojson", ".json", ".shp", ".gpkg", ".fgb")
#: Keys that make a YAML layout a real field (the rectangle reader would ignore them).
FIELD_KEYS = ("boundary", "polygons", "circles", "contain_body")
#: Generated real fields: ``KIND:SEED``.
GENERATED = ("polygons", "orchard", "farmyard")


class _UsageError(Exception):
    """A bad argument, reported as one line on stderr with exit status 2."""


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=PROG,
        description="Exact shortest collision-free path (visibility graph) on a field layout; prints JSON.",
    )
    p.add_argument("--target", type=float, nargs=2, required=True, metavar=("X", "Y"), help="target point")
    p.add_argument("--start", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"), help="default 0 0")
    p.add_argument(
        "--layout",
        default="paper",
        help="'paper' (default), 'random:SEED' (a seeded random field), the path of a YAML layout file, or a "
        "real field: a GeoJSON file, a YAML file with boundary/polygons/circles, or polygons:SEED, orchard:SEED, "
        "farmyard:SEED (generated)",
    )
    p.add_argument(
        "--lonlat",
        action="store_true",
        help="real fields read from a map: --start/--target are lon lat degrees, the path comes back in lon/lat",
    )
    p.add_argument("--radius", type=float, default=0.0, help="robot radius (obstacles grow by it)")
    p.add_argument("--clearance", type=float, default=0.0, help="extra safety margin around obstacles")
    p.add_argument(
        "--goal-radius",
        type=float,
        default=0.0,
        help="stop at this distance from the target (default 0: the path to the point; the JSON also gives the "
        "length to the goal disk of env.goal_radius, eval.json's optimal_path_length)",
    )
    return p


def _check_args(args: argparse.Namespace) -> None:
    """The checks that need no layout (and no torch): finite numbers, radii >= 0, the ``--layout`` spec's
    form and, for a file, that it exists. Raises ``_UsageError``."""
    for name in ("radius", "clearance", "goal_radius"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise _UsageError(f"--{name.replace('_', '-')} must be a non-negative number, got {v:g}")
    for name in ("start", "target"):
        if not all(math.isfinite(v) for v in getattr(args, name)):
            raise _UsageError(f"--{name} must be two finite numbers, got {getattr(args, name)}")
    spec = args.layout
    if spec.startswith("random:") or _generated(spec):
        try:
            int(spec.split(":", 1)[1])
        except ValueError:
            kind = spec.split(":", 1)[0]
            raise _UsageError(f"--layout {spec!r}: expected {kind}:SEED with an integer seed") from None
    elif spec != "paper" and not Path(spec).is_file():
        raise _UsageError(f"--layout: layout file {spec!r} does not exist")


def _load(spec: str) -> Layout:
    """The layout ``--layout`` names (imported lazily so ``--help`` stays fast)."""
    from rsac_rl.envs.layouts import load_layout, random_layout

    if spec.startswith("random:"):
        return random_layout(int(spec.split(":", 1)[1]))
    try:
        return load_layout(spec)
    except ValueError as e:
        raise _UsageError(f"--layout: {str(e).removeprefix('env.layout: ')}") from None


def default_goal_radius() -> float:
    """``env.goal_radius`` of ``conf/env/static.yaml``: the goal disk every run (and eval.json) finishes in."""
    import yaml

    from rsac_rl.configs import conf_dir

    return float(yaml.safe_load((conf_dir() / "env" / "static.yaml").read_text())["goal_radius"])


def _optima(plan: Any, goal_radius: float) -> dict[str, Any]:
    """Both optimal lengths, labelled: to the target point and to the goal disk of ``goal_radius`` (the
    ``--goal-radius`` given, else :func:`default_goal_radius`); ``plan(r)`` is the path to the disk of r."""
    disk = goal_radius if goal_radius > 0 else default_goal_radius()
    point, to_disk = (plan(r) for r in (0.0, disk))
    lengths = [p.length if p.ok else None for p in (point, to_disk)]
    words = [f"{v:.2f}" if v is not None else "no path" for v in lengths]
    return {
        "length_to_point": lengths[0],
        "length_to_goal_disk": lengths[1],
        "goal_disk_radius": disk,
        "optimal": f"to the target point: {words[0]}, to the goal disk (goal_radius {disk:g}): {words[1]}",
    }


def _generated(spec: str) -> bool:
    """Whether ``--layout`` is ``KIND:SEED`` of a field generator (and no file of that name exists)."""
    return spec.split(":", 1)[0] in GENERATED and ":" in spec and not Path(spec).exists()


def _is_field(spec: str) -> bool:
    """Whether ``--layout`` names a real field (see the module docstring); light: no torch, YAML peeked at."""
    if _generated(spec):
        return True
    suffix = Path(spec).suffix.lower()
    if suffix in FIELD_SUFFIXES:
        return True
    if suffix not in (".yaml", ".yml"):
        return False
    import yaml

    try:
        data = yaml.safe_load(Path(spec).read_text())
    except (OSError, yaml.YAMLError):
        return False  # the rectangle reader reports it, as before
    return isinstance(data, dict) and any(k in data for k in FIELD_KEYS)


def _load_field(spec: str) -> Field:
    """The real field ``--layout`` names, read and validated (no torch). Raises ``_UsageError``."""
    from rsac_rl.fields import FieldError, read_field

    try:
        if _generated(spec):
            from rsac_rl.fields.generators import generate

            kind, seed = spec.split(":", 1)
            return generate(kind, int(seed))
        return read_field(spec)
    except FieldError as e:
        raise _UsageError(f"--layout: {e}") from None


def _local_points(args: argparse.Namespace, field: Field) -> tuple[Any, Any]:
    """``--start`` / ``--target`` in the field's local metres (``[2]`` each), checked free. Raises ``_UsageError``."""
    import numpy as np

    from rsac_rl.fields import FieldError, check_point

    given = np.asarray([args.start, args.target], dtype=np.float64)
    if args.lonlat:
        if field.crs is None:
            raise _UsageError(f"--lonlat: {field.name} has no CRS (not a map field): give --start/--target in metres")
        local = field.from_lonlat(given)
    else:
        local = given
    for name, pt, raw in zip(("start", "target"), local, given, strict=True):
        try:
            check_point(field, pt, name, args.radius, args.clearance)
        except FieldError as e:
            said = f" {raw[0]:.9g} {raw[1]:.9g} (lon lat)" if args.lonlat else ""
            raise _UsageError(f"--{name}{said}: {e}") from None
    return local[0], local[1]


def _path_feature(field: Field, path: Any, properties: dict[str, Any]) -> dict[str, Any]:
    """The path ``[P, 2]`` as a GeoJSON LineString Feature: lon/lat with a CRS, else local metres."""
    from rsac_rl.fields import path_feature

    if field.crs is not None:
        return path_feature(field, path, {**properties, "frame": "lon/lat (EPSG:4326)"})
    coords = [[float(x), float(y)] for x, y in path]
    props = {**properties, "frame": "local metres (the field has no CRS)"}
    return {"type": "Feature", "properties": props, "geometry": {"type": "LineString", "coordinates": coords}}


def _run_field(args: argparse.Namespace, field: Field) -> tuple[dict[str, Any], int]:
    """:func:`_run` for a real field: the polygon planner, local metres or lon/lat in and out."""
    s, t = _local_points(args, field)
    from rsac_rl.planning.polygon_planner import shortest_path

    def plan(goal_radius: float) -> Any:
        return shortest_path(field, s, t, args.radius, args.clearance, goal_radius)

    res = plan(args.goal_radius)
    local = res.path  # [P, 2] metres ([0, 2] without a path)
    shown = field.to_lonlat(local) if args.lonlat and res.ok else local
    props = {"field": field.name, "length_m": res.length if res.ok else None, "radius": args.radius}
    props |= {"clearance": args.clearance, "goal_radius": args.goal_radius}
    out: dict[str, Any] = {
        "ok": res.ok,
        "length": res.length if res.ok else None,
        **_optima(plan, args.goal_radius),
        "waypoints": shown.tolist(),
        "waypoints_local": local.tolist(),
        "start": list(args.start),
        "target": list(args.target),
        "start_local": s.tolist(),
        "target_local": t.tolist(),
        "frame": "lonlat" if args.lonlat else "local",
        "layout": field.name,
        "crs": field.crs,
        "width": field.width,
        "height": field.height,
        "radius": args.radius,
        "clearance": args.clearance,
        "goal_radius": args.goal_radius,
        "path": _path_feature(field, res.path, props) if res.ok else None,
    }
    if not res.ok:
        out["message"] = f"no collision-free path from {s.tolist()} to {t.tolist()} (local metres) on {field.name!r}"
        return out, 1
    return out, 0


def _run(args: argparse.Namespace) -> tuple[dict[str, Any], int]:
    """The JSON object to print and the exit status (0 path found, 1 none); bad arguments raise ``_UsageError``."""
    _check_args(args)
    if _is_field(args.layout):
        return _run_field(args, _load_field(args.layout))
    if args.lonlat:
        raise _UsageError(f"--lonlat needs a map field (e.g. a GeoJSON file), not the layout {args.layout!r}")
    from rsac_rl.planning import blocked_reason, shortest_path

    layout = _load(args.layout)
    start, target = tuple(args.start), tuple(args.target)
    for name, pt in (("start", start), ("target", target)):
        why = blocked_reason(pt, layout.obstacles, layout.width, layout.height, args.radius, args.clearance)
        if why is not None:
            raise _UsageError(f"--{name}: {why}")

    def plan(goal_radius: float) -> Any:
        geometry = (layout.obstacles, layout.width, layout.height)
        return shortest_path(start, target, *geometry, args.radius, args.clearance, goal_radius)

    res = plan(args.goal_radius)
    out: dict[str, Any] = {
        "ok": res.ok,
        "length": res.length if res.ok else None,
        **_optima(plan, args.goal_radius),
        "waypoints": [[x, y] for x, y in res.waypoints],
        "start": list(start),
        "target": list(target),
        "layout": layout.name,
        "width": layout.width,
        "height": layout.height,
        "radius": args.radius,
        "clearance": args.clearance,
        "goal_radius": args.goal_radius,
    }
    if not res.ok:
        out["message"] = f"no collision-free path from {list(start)} to {list(target)} on layout {layout.name!r}"
        return out, 1
    return out, 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rsac-plan``; returns the exit status (argparse errors raise ``SystemExit(2)``)."""
    args = _parser().parse_args(argv)
    try:
        out, code = _run(args)
    except _UsageError as e:
        sys.stderr.write(error_line(f"{PROG}: {e}"))
        return 2
    sys.stdout.write(json.dumps(out) + "\n")
    return code


if __name__ == "__main__":
    sys.exit(main())
