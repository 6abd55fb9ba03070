"""Actor, critic and Q-network builders on the residual-like MLP (TorchRL modules, sized from specs).

Every builder takes its sizes from specs or integers only (no env import) and builds non-lazy layers
(explicit ``in_features``), so the returned modules are ready for a loss module without a warm-up
forward pass. Action specs may be the per-robot spec (``env.action_spec_unbatched``, preferred) or the
batched one (``env.action_spec``, leading robot dims are stripped when all robots share the same space).

Per-robot contracts (``*B`` = any batch dims, e.g. ``[N]`` robots or ``[B]`` samples):

========================  ===========================================  =================================
builder                   reads                                        writes
========================  ===========================================  =================================
``make_sac_actor``        ``observation [*B, obs_dim]``                ``loc, scale [*B, act_dim]``,
                                                                       ``action [*B, act_dim]`` in bounds
``make_discrete_actor``   ``observation``                              ``logits [*B, n]``, ``action``
                                                                       (``[*B]`` int64 for Categorical,
                                                                       ``[*B, n]`` for OneHot)
``make_sac_critic``       ``observation``, ``action [*B, act_dim]``    ``state_action_value [*B, 1]``
``make_discrete_critic``  ``observation``                              ``action_value [*B, n]``
``make_qnet``             ``observation``                              ``action_value``, ``action``,
                                                                       ``chosen_action_value [*B, 1]``
========================  ===========================================  =================================
"""

from __future__ import annotations

import torch
from tensordict.nn import InteractionType, NormalParamExtractor, TensorDictModule
from torch import nn
from torch.distributions import Categorical as TorchCategorical
from torchrl.data import Bounded, Categorical, Composite, OneHot, TensorSpec
from torchrl.modules import OneHotCategorical, ProbabilisticActor, QValueActor, TanhNormal, ValueOperator

from rsac_rl.models.residual import DuelingQNet, ResidualMLP

__all__ = [
    "action_dim_from",
    "make_discrete_actor",
    "make_discrete_critic",
    "make_qnet",
    "make_sac_actor",
    "make_sac_critic",
    "num_actions_from",
    "obs_dim_from",
    "per_robot_action_spec",
]

OBS_KEY = "observation"
ACTION_KEY = "action"


def obs_dim_from(obs_dim_or_spec: int | TensorSpec, key: str = OBS_KEY) -> int:
    """Observation size from an int, a leaf spec ``[..., obs_dim]`` or a Composite holding ``key``."""
    if isinstance(obs_dim_or_spec, int):
        return obs_dim_or_spec
    spec = obs_dim_or_spec
    if isinstance(spec, Composite):
        spec = spec[key]
    if len(spec.shape) == 0:
        raise ValueError(f"observation spec must have a trailing feature dim, got shape {spec.shape}")
    return int(spec.shape[-1])


def per_robot_action_spec(action_spec: TensorSpec) -> TensorSpec:
    """Strip leading batch (robot) dims of an action spec.

    Accepts ``Composite(action=...)`` too. Per-robot shapes: Bounded ``(act_dim,)``, Categorical ``()``,
    OneHot ``(n,)``. Raises if the robots' continuous bounds differ (one network serves all robots).
    """
    spec = action_spec
    if isinstance(spec, Composite):
        spec = spec[ACTION_KEY]
    event_ndim = 0 if isinstance(spec, Categorical) else 1  # OneHot is not a Categorical subclass
    n_lead = len(spec.shape) - event_ndim
    if n_lead < 0:
        raise ValueError(f"unsupported action spec shape {spec.shape} for {type(spec).__name__}")
    if n_lead == 0:
        return spec
    if isinstance(spec, Bounded):
        low = spec.space.low.reshape(-1, spec.shape[-1])
        high = spec.space.high.reshape(-1, spec.shape[-1])
        if not (torch.equal(low, low[:1].expand_as(low)) and torch.equal(high, high[:1].expand_as(high))):
            raise ValueError("per-robot action bounds differ; pass one robot's spec")
    return spec[(0,) * n_lead]


def action_dim_from(action_spec: TensorSpec) -> int:
    """Continuous action size (``act_dim``) of a Bounded spec (batched or per robot)."""
    spec = per_robot_action_spec(action_spec)
    if not isinstance(spec, Bounded):
        raise TypeError(f"continuous SAC needs a Bounded action spec, got {type(spec).__name__}")
    return int(spec.shape[-1])


def num_actions_from(action_spec_or_n: int | TensorSpec) -> int:
    """Number of discrete actions from an int, a Categorical or a OneHot spec."""
    if isinstance(action_spec_or_n, int):
        return action_spec_or_n
    spec = per_robot_action_spec(action_spec_or_n)
    if not isinstance(spec, (Categorical, OneHot)):
        raise TypeError(f"discrete agents need a Categorical or OneHot spec, got {type(spec).__name__}")
    return int(spec.space.n)


def _bounds(spec: Bounded) -> tuple[float | torch.Tensor, float | torch.Tensor]:
    """TanhNormal bounds: Python floats when uniform over dims (device-free, no per-call tensor checks)."""
    low, high = spec.space.low, spec.space.high
    if bool((low == low.flatten()[0]).all()) and bool((high == high.flatten()[0]).all()):
        return float(low.flatten()[0]), float(high.flatten()[0])
    return low.clone(), high.clone()


def make_sac_actor(
    obs_dim_or_spec: int | TensorSpec,
    action_spec: TensorSpec,
    hidden: int = 256,
    depth: int = 3,
    residual: bool = True,
    *,
    activation: type[nn.Module] = nn.ReLU,
    bearing_at: int | None = None,
    scale_mapping: str = "biased_softplus_1.0",
    scale_lb: float = 1e-4,
    return_log_prob: bool = False,
) -> ProbabilisticActor:
    """Tanh-Gaussian SAC actor (R-SAC when ``residual``): ``observation -> action`` in the spec's box.

    Net: ``ResidualMLP(obs_dim, 2 * act_dim)`` -> ``NormalParamExtractor`` -> ``loc, scale [*B, act_dim]``
    -> ``TanhNormal(low, high)``; samples under ``InteractionType.RANDOM`` by default (use
    ``set_exploration_type(DETERMINISTIC)`` for evaluation).
    """
    spec = per_robot_action_spec(action_spec)
    act_dim = action_dim_from(spec)
    net = nn.Sequential(
        ResidualMLP(
            obs_dim_from(obs_dim_or_spec), 2 * act_dim, hidden, depth, residual, activation, bearing_at=bearing_at
        ),
        NormalParamExtractor(scale_mapping=scale_mapping, scale_lb=scale_lb),
    )
    low, high = _bounds(spec)
    return ProbabilisticActor(
        TensorDictModule(net, in_keys=[OBS_KEY], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        out_keys=[ACTION_KEY],
        spec=Composite({ACTION_KEY: spec}),
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high, "tanh_loc": False},
        default_interaction_type=InteractionType.RANDOM,
        return_log_prob=return_log_prob,
    )


def make_discrete_actor(
    obs_dim_or_spec: int | TensorSpec,
    action_spec: TensorSpec,
    hidden: int = 256,
    depth: int = 3,
    residual: bool = True,
    *,
    activation: type[nn.Module] = nn.ReLU,
    bearing_at: int | None = None,
    return_log_prob: bool = False,
) -> ProbabilisticActor:
    """Categorical policy for discrete SAC: ``observation -> logits [*B, n] -> action``.

    The distribution follows the spec type: ``torch.distributions.Categorical`` for a ``Categorical`` spec
    (action int64 ``[*B]``, no trailing dim) and TorchRL's ``OneHotCategorical`` for a ``OneHot`` spec
    (action ``[*B, n]``).
    """
    spec = per_robot_action_spec(action_spec)
    n = num_actions_from(spec)
    dist_class = OneHotCategorical if isinstance(spec, OneHot) else TorchCategorical
    net = ResidualMLP(obs_dim_from(obs_dim_or_spec), n, hidden, depth, residual, activation, bearing_at=bearing_at)
    return ProbabilisticActor(
        TensorDictModule(net, in_keys=[OBS_KEY], out_keys=["logits"]),
        in_keys=["logits"],
        out_keys=[ACTION_KEY],
        spec=Composite({ACTION_KEY: spec}),
        distribution_class=dist_class,
        default_interaction_type=InteractionType.RANDOM,
        return_log_prob=return_log_prob,
    )


def make_sac_critic(
    obs_dim_or_spec: int | TensorSpec,
    action_spec: TensorSpec,
    hidden: int = 256,
    depth: int = 3,
    residual: bool = True,
    *,
    activation: type[nn.Module] = nn.ReLU,
    bearing_at: int | None = None,
) -> ValueOperator:
    """Q(s, a) critic: ``(observation, action) -> state_action_value [*B, 1]``.

    One network; ``SACLoss(num_qvalue_nets=2)`` stacks its parameters into twin critics (vmapped).
    The residual skip carries the concatenated ``[observation, action]`` into every hidden layer.
    """
    in_features = obs_dim_from(obs_dim_or_spec) + action_dim_from(action_spec)
    net = ResidualMLP(in_features, 1, hidden, depth, residual, activation, bearing_at=bearing_at)
    return ValueOperator(net, in_keys=[OBS_KEY, ACTION_KEY], out_keys=["state_action_value"])


def make_discrete_critic(
    obs_dim_or_spec: int | TensorSpec,
    action_spec_or_n: int | TensorSpec,
    hidden: int = 256,
    depth: int = 3,
    residual: bool = True,
    *,
    activation: type[nn.Module] = nn.ReLU,
    bearing_at: int | None = None,
) -> TensorDictModule:
    """Discrete SAC critic: ``observation -> action_value [*B, n]`` (Q for every action)."""
    n = num_actions_from(action_spec_or_n)
    net = ResidualMLP(obs_dim_from(obs_dim_or_spec), n, hidden, depth, residual, activation, bearing_at=bearing_at)
    return TensorDictModule(net, in_keys=[OBS_KEY], out_keys=["action_value"])


def make_qnet(
    obs_dim_or_spec: int | TensorSpec,
    action_spec: TensorSpec,
    hidden: int = 256,
    depth: int = 3,
    residual: bool = True,
    dueling: bool = False,
    *,
    activation: type[nn.Module] = nn.ReLU,
    bearing_at: int | None = None,
) -> QValueActor:
    """Greedy Q-value actor for DQN / D3QN: ``observation -> action_value [*B, n]`` + argmax ``action``.

    ``dueling=True`` uses :class:`~rsac_rl.models.residual.DuelingQNet` (``V + A - mean(A)``), otherwise a
    :class:`~rsac_rl.models.residual.ResidualMLP`. The action encoding follows the spec (``Categorical`` ->
    int64 ``[*B]``; ``OneHot`` -> ``[*B, n]``, written as int64 by TorchRL).
    """
    spec = per_robot_action_spec(action_spec)
    n = num_actions_from(spec)
    in_features = obs_dim_from(obs_dim_or_spec)
    net: nn.Module
    if dueling:
        net = DuelingQNet(in_features, n, hidden, depth, residual, activation, bearing_at=bearing_at)
    else:
        net = ResidualMLP(in_features, n, hidden, depth, residual, activation, bearing_at=bearing_at)
    return QValueActor(net, in_keys=[OBS_KEY], spec=spec)
