"""Export a trained policy as a plain network ``observation [B, D] -> action``: ONNX or a ``torch.export``
program (``rsac-export``). The exported network is the policy's deterministic action, as evaluated:

* SAC (continuous): ``tanh(loc)`` mapped to the action box (``[B, 2]`` float32 in ``[-1, 1]``),
* discrete SAC: the most probable heading, DQN / D3QN: the greedy heading (``[B]`` int64).

The file carries the env constants a robot needs to build observations and turn actions into moves
(``rsac_rl.deploy.runtime``): field size, lidar rays and range, step length, number of headings; for a
steering robot (``env.robot.kinematics=unicycle|ackermann``) also ``kinematics``, the constants that turn
the action into its command (:data:`rsac_rl.deploy.steering.KINEMATICS_KEYS`). A holonomic policy's file has
no ``kinematics`` key (as before steering robots existed), which the runtime reads as holonomic. A
map-conditioned policy (``env.map_observation.kind=raster|rays``) records ``map_observation`` (its view's
resolved constants: :meth:`rsac_rl.envs.map_view.MapSpec.resolved`); its field's rasters are a file of their
own (:func:`export_map`, ``rsac-export ... map=FIELD``).
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any

import torch

from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.models.policy import GreedyNet

__all__ = [
    "DeterministicPolicy",
    "export_map",
    "export_onnx",
    "export_pt2",
    "map_constants",
    "policy_constants",
    "steering_constants",
]

#: The env keys the runtime needs, recorded in every exported file.
CONSTANT_KEYS = ("step_length", "lidar_range", "num_headings", "lidar_rays")


class DeterministicPolicy(GreedyNet):
    """``observation [B, D]`` float32 -> the policy's deterministic action (module docstring), as a plain
    ``nn.Module`` over the checkpoint's network (no TensorDict, no TorchRL at run time)."""

    def __init__(self, ckpt: dict[str, Any]) -> None:
        super().__init__(*load_policy(ckpt))


def policy_constants(ckpt: dict[str, Any]) -> dict[str, Any]:
    """The env constants of a checkpoint (field size, lidar rays and range, step length, headings, action;
    ``kinematics`` for a steering robot: :func:`steering_constants`); ValueError on a steering checkpoint
    whose observation width is not ``9 + 2R``."""
    from rsac_rl.envs import FieldEnv
    from rsac_rl.envs.layouts import RandomLayoutSpec, load_layout
    from rsac_rl.envs.map_view import MapSpec

    defaults = {k: p.default for k, p in inspect.signature(FieldEnv.__init__).parameters.items()}
    env = {**defaults, **(trained_env(ckpt) or {})}  # a checkpoint without an env config: FieldEnv's defaults
    out = {k: env[k] for k in CONSTANT_KEYS}
    layout = env["layout"]
    field = RandomLayoutSpec(**(env["random_layout"] or {})) if layout == "random" else load_layout(layout)
    out["width"], out["height"] = float(field.width), float(field.height)
    meta = ckpt["policy_meta"]
    out |= {"action": meta["action"], "algo": meta.get("algo", "rsac"), "obs_dim": int(meta["obs_dim"])}
    kin = steering_constants(env)
    view = map_constants(env)
    extra = MapSpec.from_any(env.get("map_observation")).dim
    if view is not None:
        out["map_observation"] = view
    if kin is not None:
        if out["obs_dim"] != 9 + 2 * out["lidar_rays"] + extra:
            raise ValueError(
                f"a {kin['kind']} policy observes 9 + 2 * lidar_rays (+ the map view) = "
                f"{9 + 2 * out['lidar_rays'] + extra} values, the checkpoint's observes {out['obs_dim']}"
            )
        out["kinematics"] = kin
    return out


def map_constants(env: dict[str, Any]) -> dict[str, Any] | None:
    """A map-conditioned policy's view (``env.map_observation`` with its defaults resolved); None without one."""
    from rsac_rl.envs.map_view import MapSpec

    spec = MapSpec.from_any(env.get("map_observation"))
    if not spec.active:
        return None
    return spec.resolved(float(env["step_length"]), float(env["lidar_range"]))


def export_map(checkpoint: str | Path, layout: str, out: str | Path) -> Path:
    """Write the raster of the field ``layout`` (a field file, ``paper`` or ``KIND:SEED``) that the checkpoint's
    map-conditioned policy reads at run time (``.npz``: :func:`rsac_rl.deploy.map_raster.load_map`).

    Raises:
        ValueError: the checkpoint's policy does not observe a map.
    """
    from rsac_rl.configs import env_kwargs
    from rsac_rl.envs import FieldEnv

    ckpt = read_checkpoint(checkpoint)
    env_cfg = trained_env(ckpt) or {}
    if map_constants(env_cfg) is None:
        raise ValueError("map=FIELD: the checkpoint's policy does not observe a map (env.map_observation.kind=none)")
    kw = env_kwargs({**env_cfg, "layout": layout}, num_envs=1, start="random", target="random", dynamic=False)
    env = FieldEnv(**kw)
    assert env.map_view is not None
    return env.map_view.raster.save(out)


def steering_constants(env: dict[str, Any]) -> dict[str, Any] | None:
    """The steering robot's constants of an ``env`` config (:data:`~rsac_rl.deploy.steering.KINEMATICS_KEYS`,
    as ``rsac_rl.envs.kinematics.make_kinematics`` builds them); None for a holonomic robot."""
    from rsac_rl.deploy.steering import KINEMATICS_KEYS
    from rsac_rl.envs.kinematics import make_kinematics

    kin = make_kinematics(env.get("robot"), float(env["step_length"]))
    if kin is None:
        return None
    return {k: getattr(kin, k) for k in KINEMATICS_KEYS}


def export_onnx(checkpoint: str | Path, out: str | Path, opset: int = 18) -> Path:
    """Write the checkpoint's deterministic policy to ``out`` (ONNX, dynamic batch ``B``); the env constants
    go into the model's metadata (``rsac_rl`` key, JSON)."""
    import onnx

    ckpt = read_checkpoint(checkpoint)
    policy = DeterministicPolicy(ckpt).eval()
    example = torch.zeros(1, policy.obs_dim)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        policy,
        (example,),
        str(out),
        input_names=["observation"],
        output_names=["action"],
        dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}},
        opset_version=opset,
        dynamo=False,
    )
    model = onnx.load(str(out))
    entry = model.metadata_props.add()
    entry.key, entry.value = "rsac_rl", json.dumps(policy_constants(ckpt))
    onnx.save(model, str(out))
    return out


def export_pt2(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the checkpoint's deterministic policy as a ``torch.export`` program (``torch.export.load``),
    dynamic batch; the env constants go into a ``<out>.json`` beside it."""
    ckpt = read_checkpoint(checkpoint)
    policy = DeterministicPolicy(ckpt).eval()
    batch = torch.export.Dim("batch", min=1)
    program = torch.export.export(policy, (torch.zeros(2, policy.obs_dim),), dynamic_shapes=({0: batch},))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.export.save(program, str(out))
    out.with_suffix(out.suffix + ".json").write_text(json.dumps(policy_constants(ckpt), indent=1))
    return out
