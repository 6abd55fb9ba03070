"""``rsac-plan``: the exact shortest path for one start and target, printed as one JSON object.

Examples::

    rsac-plan --target 500 500
    rsac-plan --start 10 10 --target 600 300 --layout my_field.yaml --radius 5 --clearance 2
    rsac-plan --target 500 500 --layout random:17 --goal-radius 10

``length`` is the path to ``--goal-radius`` of the target (default 0: to the point). Both optima are
printed beside it, labelled: ``length_to_point`` (to the target point) and ``length_to_goal_disk`` (to the
disk of ``goal_disk_radius`` around it: ``--goal-radius`` if given, else ``env.goal_radius`` of
``conf/env/static.yaml``, the finish line of the robot and eval.json's ``optimal_path_length``), with
``optimal`` saying it in words: ``to the target point: 712.92, to the goal disk (goal_radius 5): 707.92``.

Exit status: 0 a path was found; 1 no collision-free path exists (the JSON then has ``"ok": false`` and
``"length": null``); 2 bad arguments (a point outside the field or inside an obstacle, an unreadable
layout file, a negative radius...), with one line ``[rsac_rl] ERROR: ...`` on stderr. The arguments and the
layout file's presence are checked before torch loads (``--help`` and most bad arguments answer at once).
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

PROG = "rsac-plan"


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
        help="'paper' (default), 'random:SEED' (a seeded random field) or the path of a YAML layout file",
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
    if spec.startswith("random:"):
        try:
            int(spec.split(":", 1)[1])
        except ValueError:
            raise _UsageError(f"--layout {spec!r}: expected random:SEED with an integer seed") from None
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


def _run(args: argparse.Namespace) -> tuple[dict[str, Any], int]:
    """The JSON object to print and the exit status (0 path found, 1 none); bad arguments raise ``_UsageError``."""
    _check_args(args)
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
