"""``rsac-export checkpoint=PATH format=onnx|pt2 out=FILE``: a trained policy for a robot.

Writes the checkpoint's deterministic policy (``rsac_rl.deploy.export``); ``rsac_rl.deploy.runtime`` runs an
ONNX file with numpy and onnxruntime only, for every ``env.robot.kinematics`` (a steering robot's file records
its kinematics; the runtime turns the action into its ``(v, w)`` or ``(v, steering angle)`` command). Bad
arguments or an unreadable checkpoint: one line ``[rsac_rl] ERROR: ...``, exit 2; the arguments and the
checkpoint's presence are checked before torch loads.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from rsac_rl.cli.errors import error_line

log = logging.getLogger("rsac_rl")

__all__ = ["USAGE", "main"]

FORMATS = ("onnx", "pt2")

USAGE = """usage: rsac-export checkpoint=PATH [format=onnx|pt2] [out=FILE] [map=FIELD]

Export a trained policy (the deterministic actor of an rsac-train checkpoint) for a robot: holonomic, or
steering (env.robot.kinematics=unicycle|ackermann: the file records the kinematics, and the runtime returns
the command (v, w) or (v, steering angle) within the robot's limits).

arguments:
  checkpoint=PATH  a checkpoint of a run: RUN/checkpoints/last.pt, best.pt or pretrained.pt (required)
  format=FORMAT    onnx (default; runs with numpy + onnxruntime: rsac_rl.deploy.runtime) or pt2 (torch.export)
  out=FILE         the file to write (default: the checkpoint's path with the format's suffix)
  map=FIELD        a map-conditioned policy (env.map_observation.kind=raster): also write FIELD's raster
                   (a field file, paper or KIND:SEED) to OUT.map.npz, for OnnxPolicy(..., map=OUT.map.npz)
  -h, --help       show this help and exit

Exit status: 0 written; 2 bad arguments or an unreadable checkpoint (one line on stderr).
"""


def _args(argv: Sequence[str]) -> dict[str, str]:
    """The arguments as a dict with ``format`` and ``out`` filled in; raises ``ValueError`` naming what is wrong
    (an unknown argument, no checkpoint, a missing checkpoint file, an unknown format)."""
    args = dict(a.split("=", 1) for a in argv if "=" in a)
    bad = [a for a in argv if "=" not in a] + sorted(set(args) - {"checkpoint", "format", "out", "map"})
    if bad:
        raise ValueError(f"unknown argument {bad[0]!r}: use checkpoint=PATH format=onnx|pt2 out=FILE (see --help)")
    if "checkpoint" not in args:
        raise ValueError("checkpoint=PATH is required (see rsac-export --help)")
    fmt = args.setdefault("format", "onnx")
    if fmt not in FORMATS:
        raise ValueError(f"format={fmt!r} is invalid: one of {', '.join(FORMATS)}")
    if not Path(args["checkpoint"]).is_file():
        raise ValueError(f"checkpoint: file {args['checkpoint']!r} does not exist")
    args.setdefault("out", str(Path(args["checkpoint"]).with_suffix(f".{fmt}")))
    return args


def _robot(out: Path, fmt: str) -> str:
    """``", unicycle robot"`` (or ackermann) for a steering policy's file, ``""`` for a holonomic one."""
    import json

    if fmt == "onnx":
        import onnx

        meta = {p.key: p.value for p in onnx.load(str(out), load_external_data=False).metadata_props}
        constants = json.loads(meta.get("rsac_rl", "{}"))
    else:
        constants = json.loads(out.with_suffix(out.suffix + ".json").read_text())
    kin = constants.get("kinematics")
    return "" if kin is None else f", {kin['kind']} robot"


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rsac-export``; returns (and exits with) 0, or 2 on bad input."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in argv):
        sys.stdout.write(USAGE)
        return 0
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(levelname)s: %(message)s")
    try:
        args = _args(argv)
        from rsac_rl.deploy.export import export_onnx, export_pt2

        write = export_onnx if args["format"] == "onnx" else export_pt2
        out = write(args["checkpoint"], args["out"])
        if "map" in args:
            from rsac_rl.deploy.export import export_map

            log.info("wrote %s (the field's raster)", export_map(args["checkpoint"], args["map"], f"{out}.map.npz"))
    except (ValueError, ImportError) as e:
        sys.stderr.write(error_line(str(e)))
        return 2
    log.info("wrote %s (%s%s)", out, args["format"], _robot(out, args["format"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
