"""``rsac-export checkpoint=PATH format=onnx|pt2 out=FILE``: a trained policy for a robot.

Writes the checkpoint's deterministic policy (``rsac_rl.deploy.export``); ``rsac_rl.deploy.runtime`` runs an
ONNX file with numpy and onnxruntime only. Bad arguments or an unreadable checkpoint: one line, exit 2.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path

log = logging.getLogger("rsac_rl")

__all__ = ["main"]

FORMATS = ("onnx", "pt2")


def _args(argv: Sequence[str]) -> dict[str, str]:
    args = dict(a.split("=", 1) for a in argv if "=" in a)
    bad = [a for a in argv if "=" not in a] + sorted(set(args) - {"checkpoint", "format", "out"})
    if bad:
        raise ValueError(f"unknown argument {bad[0]!r}: use checkpoint=PATH format=onnx|pt2 out=FILE")
    if "checkpoint" not in args:
        raise ValueError("checkpoint=PATH is required")
    fmt = args.setdefault("format", "onnx")
    if fmt not in FORMATS:
        raise ValueError(f"format={fmt!r} is invalid: one of {', '.join(FORMATS)}")
    args.setdefault("out", str(Path(args["checkpoint"]).with_suffix(f".{fmt}")))
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rsac-export``; returns (and exits with) 0, or 2 on bad input."""
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(levelname)s: %(message)s")
    try:
        args = _args(sys.argv[1:] if argv is None else argv)
        from rsac_rl.deploy.export import export_onnx, export_pt2

        write = export_onnx if args["format"] == "onnx" else export_pt2
        out = write(args["checkpoint"], args["out"])
    except (ValueError, ImportError) as e:
        log.error("%s", e)
        if argv is None:
            sys.exit(2)
        return 2
    log.info("wrote %s (%s)", out, args["format"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
