"""Run an exported policy on a robot with numpy and onnxruntime only (no torch, no TorchRL).

Control loop of a holonomic robot (one decision per step; ``read_pose``, ``read_lidar``, ``drive`` are the
robot's own)::

    policy = OnnxPolicy("policy.onnx")                     # constants: field size, lidar, step length
    prev = None
    while not arrived:
        lidar = read_lidar()                               # [R] ranges at the headings 2*pi*k/R
        move = policy.act(read_pose(), target, lidar, prev)  # [2] displacement, at most step_length
        drive(move)
        prev = lidar

A steering robot (``policy.kinematics`` is not None: ``unicycle`` or ``ackermann``) also gives its heading
and its previous command, and gets a command back::

    cmd = np.zeros(2)                                      # (v, w) or (v, steering angle); at rest
    while not arrived:
        lidar = read_lidar()                               # [R] ray k at heading + 2*pi*k/R (turns with it)
        xy, heading = read_pose()
        cmd = policy.act(xy, target, lidar, prev, heading=heading, velocity=cmd)
        drive(cmd)                                         # v per step, w rad/step or the steering angle
        prev = lidar

Shapes: ``position``, ``target`` ``[2]`` or ``[N, 2]`` (field units, origin at the lower-left corner);
``heading`` ``[]``, ``[N]`` or ``[N, 1]`` (radians, from +x toward +y); ``velocity`` ``[2]`` or ``[N, 2]``;
``lidar`` ``[R]`` or ``[N, R]`` ranges (capped at ``lidar_range``); observations ``[N, 5 + 2R]`` float32
(holonomic) or ``[N, 9 + 2R]`` (steering).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rsac_rl.deploy.map_raster import FieldMap, load_map, map_view
from rsac_rl.deploy.steering import command, ego_observation, heading_change

__all__ = ["OnnxPolicy", "command", "displacement", "ego_observation", "heading_change", "headings", "observation"]


def observation(
    position: Any,
    target: Any,
    lidar: Any,
    prev_lidar: Any | None = None,
    *,
    width: float,
    height: float,
    lidar_range: float,
    step_length: float,
    heading: Any | None = None,
    velocity: Any | None = None,
    kinematics: Mapping[str, Any] | None = None,
) -> np.ndarray:
    """The policy's observation, exactly as ``FieldEnv`` builds it.

    Holonomic (``kinematics`` None) ``[N, 5 + 2R]``: position scaled to ``[-1, 1]``, the vector to the target
    and its length (over the field's longer side), lidar ranges over ``lidar_range`` and their change since
    the previous step over ``2 * step_length`` (clipped to ``[-1, 1]``; zero without ``prev_lidar``, as at an
    episode's start). A steering robot (``kinematics``: the exported constants' ``kinematics``) ``[N, 9 + 2R]``
    from its ``heading`` and ``velocity`` too: :func:`~rsac_rl.deploy.steering.ego_observation`."""
    if kinematics is not None:
        if heading is None:
            raise ValueError(f"a {kinematics['kind']} robot's observation needs its heading")
        geom = dict(width=width, height=height, lidar_range=lidar_range, step_length=step_length)
        return ego_observation(position, heading, target, velocity, lidar, prev_lidar, kinematics=kinematics, **geom)
    pos = np.atleast_2d(np.asarray(position, dtype=np.float32))
    tgt = np.atleast_2d(np.asarray(target, dtype=np.float32))
    ranges = np.minimum(np.atleast_2d(np.asarray(lidar, dtype=np.float32)), np.float32(lidar_range))
    prev = (
        ranges
        if prev_lidar is None
        else np.minimum(np.atleast_2d(np.asarray(prev_lidar, dtype=np.float32)), lidar_range)
    )
    field = np.array([width, height], dtype=np.float32)
    rel = (tgt - pos) / np.float32(max(width, height))
    parts = [
        pos / field * 2 - 1,
        rel,
        np.linalg.norm(rel, axis=-1, keepdims=True),
        ranges / np.float32(lidar_range),
        np.clip((ranges - prev) / np.float32(2 * step_length), -1, 1),
    ]
    return np.concatenate(parts, axis=-1).astype(np.float32)


def headings(num_headings: int) -> np.ndarray:
    """The unit vectors ``[K, 2]`` of the discrete actions (heading ``k`` at ``2 * pi * k / K``)."""
    ang = np.arange(num_headings, dtype=np.float64) * (2 * math.pi / num_headings)
    u = np.stack([np.cos(ang), np.sin(ang)], -1)
    return np.where(np.abs(u) < 1e-12, 0.0, u).astype(np.float32)


def displacement(action: Any, step_length: float, num_headings: int | None = None) -> np.ndarray:
    """The move ``[N, 2]`` an action asks for, as ``FieldEnv`` applies it: a continuous action ``[N, 2]``
    in ``[-1, 1]`` scaled by ``step_length`` and clipped to that length; a heading index ``[N]`` one full step."""
    if num_headings is not None:
        return headings(num_headings)[np.asarray(action, dtype=np.int64).reshape(-1)] * np.float32(step_length)
    d = np.atleast_2d(np.asarray(action, dtype=np.float32)) * np.float32(step_length)
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return d * (np.float32(step_length) / np.maximum(norm, np.float32(step_length)))


class OnnxPolicy:
    """An exported policy file (``rsac-export format=onnx``) in onnxruntime.

    ``policy(obs [N, D]) -> action`` (``[N, 2]`` float32 or ``[N]`` int64 headings); :meth:`act` goes from
    the robot's readings to the move (holonomic) or the command (steering). ``constants`` holds what the file
    recorded about its env; ``kinematics`` its steering robot's constants (None: holonomic).

    Args:
        path: the ``.onnx`` file.
        providers: onnxruntime execution providers.
        threads: the session's intra-op threads. None: :func:`rsac_rl.threads.onnxruntime_threads`
            (``RSAC_THREADS``, else ``OMP_NUM_THREADS``, else 1: onnxruntime's default of one spinning thread
            per core falls off a cliff when another process keeps a core busy; a policy of a few small
            layers gains nothing from more).
        map: a map-conditioned policy's field raster (``rsac-export ... map=FIELD`` writes ``<out>.map.npz``):
            :meth:`act` appends the view at the robot's pose and takes the field's size from it.
    """

    def __init__(
        self,
        path: str | Path,
        providers: tuple[str, ...] = ("CPUExecutionProvider",),
        threads: int | None = None,
        map: str | Path | None = None,  # noqa: A002 (the field's map: the name users read)
    ) -> None:
        import onnxruntime as ort

        from rsac_rl.threads import onnxruntime_threads

        options = ort.SessionOptions()
        self.threads = onnxruntime_threads(threads)
        if self.threads is not None:
            options.intra_op_num_threads = self.threads
            options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), sess_options=options, providers=list(providers))
        meta = self.session.get_modelmeta().custom_metadata_map
        if "rsac_rl" not in meta:
            raise ValueError(f"{path}: not an rsac-export file (no rsac_rl metadata)")
        self.constants: dict[str, Any] = json.loads(meta["rsac_rl"])
        self.kinematics: dict[str, Any] | None = self.constants.get("kinematics")  # absent: holonomic
        self.map_spec: dict[str, Any] | None = self.constants.get("map_observation")
        self.field_map: FieldMap | None = None
        if self.map_spec is not None:
            if map is None:
                raise ValueError(
                    f"{path}: this policy observes its field's map: pass map=<the .map.npz that "
                    "rsac-export checkpoint=... map=FIELD writes>"
                )
            self.field_map = load_map(map)
            if not math.isclose(self.field_map.cell_size, self.map_spec["cell_size"], rel_tol=1e-6):
                size = self.map_spec["cell_size"]
                raise ValueError(f"{map}: cells of {self.field_map.cell_size:g}, the policy's view has {size:g}")

    def with_map(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` ``[N, D]`` with the map view appended (a map-conditioned policy; unchanged otherwise)."""
        if self.field_map is None or self.map_spec is None:
            return obs
        view = map_view(obs, self.field_map, self.map_spec, self.kinematics is not None)
        return np.concatenate([obs, view], -1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.session.run(None, {"observation": np.asarray(obs, dtype=np.float32)})[0]

    def act(
        self,
        position: Any,
        target: Any,
        lidar: Any,
        prev_lidar: Any | None = None,
        *,
        heading: Any | None = None,
        velocity: Any | None = None,
    ) -> np.ndarray:
        """What the robot does next, ``[N, 2]`` (or ``[2]`` for one robot given as ``position`` ``[2]``).

        Holonomic: the move toward ``target``. Steering: the command ``(v, w)`` (unicycle) or ``(v, steering
        angle)`` (ackermann) after the limits, from the ``heading`` and the previous command ``velocity``
        (None: at rest), as the env executes it (:func:`~rsac_rl.deploy.steering.command`)."""
        c = self.constants
        geom = {k: c[k] for k in ("width", "height", "lidar_range", "step_length")}
        if self.field_map is not None:  # the field the robot is on (a generalist was trained on many)
            geom |= {"width": self.field_map.width, "height": self.field_map.height}
        kin = self.kinematics
        if kin is None:
            action = self(self.with_map(observation(position, target, lidar, prev_lidar, **geom)))
            discrete = c["action"] == "discrete"
            out = displacement(action, c["step_length"], c["num_headings"] if discrete else None)
        else:
            if heading is None:
                raise ValueError(f"a {kin['kind']} robot's act needs its heading")
            obs = ego_observation(position, heading, target, velocity, lidar, prev_lidar, kinematics=kin, **geom)
            out = command(self(self.with_map(obs)), velocity, kin)  # velocity None: at rest, in both
        return out[0] if np.ndim(position) == 1 else out
