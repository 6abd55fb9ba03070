"""Residual-like (D2RL-style) MLP of the R-SAC paper and a dueling Q-network built on it.

Paper reference: *The Intelligent Path Planning System of Agricultural Robot via Reinforcement Learning*
(MDPI, 2022; not in this repository) §3.1, Fig. 3 ("The residual-like network used in reinforcement
learning"): *"it adds the state input to the output of each layer as a joint input to the next layer of the
network"*. Every hidden layer after the first therefore sees ``[h_{k-1}, x]`` (a dense skip connection from
the raw input, as in D2RL, Sinha et al. 2020), which keeps the input information and an identity-like
gradient path in deep actor / critic networks.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["DuelingHead", "DuelingQNet", "ResidualMLP"]


class ResidualMLP(nn.Module):
    """Residual-like (D2RL-style) MLP: the raw input is concatenated to the input of every hidden layer.

    With ``residual=True`` (the paper's R-SAC network, Fig. 3)::

        x   = cat(inputs, -1)                     # [*B, in_features]
        h_1 = act(W_1 x)                          # W_1: in_features -> hidden
        h_k = act(W_k cat(h_{k-1}, x))  k >= 2    # W_k: hidden + in_features -> hidden
        y   = W_out h_L                           # W_out: hidden -> out_features, L = depth

    With ``residual=False`` it is a plain MLP of the same width and depth (``h_k = act(W_k h_{k-1})``,
    ``W_k: hidden -> hidden``).

    Shape contract: ``forward(*inputs)`` takes one or more tensors ``[*B, d_i]`` with identical batch dims
    ``*B`` and ``sum(d_i) == in_features`` (a critic receives ``observation`` and ``action``); it returns
    ``[*B, out_features]``, or the last hidden activation ``[*B, hidden]`` when ``out_features is None``
    (used as the trunk of :class:`DuelingQNet`).

    The module is stateless apart from its parameters and uses only out-of-place tensor ops, so it works
    under ``torch.func.vmap`` (``SACLoss`` vmaps over the stacked twin critics) and ``torch.compile``.

    Args:
        in_features: size of the concatenated input.
        out_features: size of the output; ``None`` drops the output layer and returns ``h_L``.
        hidden: width of every hidden layer (the paper uses 2**8 = 256).
        depth: number of hidden layers ``L`` (>= 1).
        residual: concatenate the raw input to the input of hidden layers 2..L.
        activation: activation class, instantiated once per hidden layer.
        bearing_at: ``model.target_bearing``: the index of the target vector's first component in the input
            (its 2 components ``input[..., i:i + 2]``); its unit vector is appended to the input (``x`` above
            is then ``[*B, in_features + 2]``), a scale-free direction to the target, which the vector
            itself (over the field's size) gives only to within its tiny length next to the target.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int | None,
        hidden: int = 256,
        depth: int = 3,
        residual: bool = True,
        activation: type[nn.Module] = nn.ReLU,
        bearing_at: int | None = None,
    ) -> None:
        super().__init__()
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        if in_features < 1 or hidden < 1:
            raise ValueError(f"in_features and hidden must be >= 1, got {in_features}, {hidden}")
        self.in_features = int(in_features)
        self.out_features = None if out_features is None else int(out_features)
        self.hidden = int(hidden)
        self.depth = int(depth)
        self.residual = bool(residual)
        self.bearing_at = None if bearing_at is None else int(bearing_at)
        if self.bearing_at is not None and not 0 <= self.bearing_at <= self.in_features - 2:
            raise ValueError(f"bearing_at must index 2 input features of {self.in_features}, got {bearing_at}")
        width = self.in_features + (0 if self.bearing_at is None else 2)
        skip = width if self.residual else 0
        self.layers = nn.ModuleList(
            [nn.Linear(width, self.hidden)]
            + [nn.Linear(self.hidden + skip, self.hidden) for _ in range(self.depth - 1)]
        )
        self.activations = nn.ModuleList([activation() for _ in range(self.depth)])
        self.out: nn.Module = nn.Identity() if self.out_features is None else nn.Linear(self.hidden, self.out_features)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Map ``inputs`` (``[*B, d_i]`` each, concatenated on the last dim) to ``[*B, out_features]``."""
        x = self._input(inputs)
        h = self.activations[0](self.layers[0](x))
        for layer, act in zip(self.layers[1:], self.activations[1:], strict=True):
            h = act(layer(torch.cat([h, x], dim=-1) if self.residual else h))
        return self.out(h)

    def forward_stacked(
        self, params: Sequence[torch.Tensor], *inputs: torch.Tensor, loop: bool = False
    ) -> torch.Tensor:
        """``K`` copies of this network on shared inputs: ``params`` are its parameters in ``named_parameters()``
        order, each with a leading ``K`` dim (TorchRL's stacked twin critics); returns ``[K, B, out_features]``.

        The numbers are, op for op, those of ``torch.func.vmap`` over the parameters with the inputs shared
        (``in_dims=(None, 0)``: what ``SACLoss`` computes for its critics, a linear layer becoming ``matmul(x,
        W.mT) + b`` on the stacked tensors, i.e. ``bmm``) and with ``loop=True`` those of TorchRL's
        ``deactivate_vmap`` (one ordinary call per copy, stacked), without swapping parameters into the module.
        Inputs are ``[B, d_i]`` (one batch dim, as in a loss); the module itself is not used for its parameters.
        """
        if loop:  # TorchRL's pseudo-vmap: params unbound, the module called once per copy, outputs stacked
            copies = zip(*(p.unbind(0) for p in params), strict=True)
            return torch.stack([self._forward_with(list(c), *inputs) for c in copies], 0)
        x = self._input(inputs)
        if x.dim() != 2:
            raise ValueError(f"forward_stacked takes [B, d] inputs, got {tuple(x.shape)}")
        k = params[0].shape[0]

        def linear(h: torch.Tensor, i: int) -> torch.Tensor:  # vmap's addmm: mm as matmul, then the bias added
            out = torch.matmul(h, params[i].mT)
            return params[i + 1].unsqueeze(1) + out

        h = self.activations[0](linear(x, 0))
        for j, act in enumerate(self.activations[1:], start=1):  # vmap's cat expands the shared input each time
            h = act(linear(torch.cat([h, x.expand(k, *x.shape)], dim=-1) if self.residual else h, 2 * j))
        return h if self.out_features is None else linear(h, 2 * self.depth)

    def _forward_with(self, params: Sequence[torch.Tensor], *inputs: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` with ``params`` (``named_parameters()`` order) in place of the module's own."""
        x = self._input(inputs)
        h = self.activations[0](nn.functional.linear(x, params[0], params[1]))
        for j, act in enumerate(self.activations[1:], start=1):
            h = act(nn.functional.linear(torch.cat([h, x], dim=-1) if self.residual else h, *params[2 * j : 2 * j + 2]))
        return h if self.out_features is None else nn.functional.linear(h, *params[2 * self.depth : 2 * self.depth + 2])

    def _input(self, inputs: Sequence[torch.Tensor]) -> torch.Tensor:
        """``x``: the inputs concatenated ``[*B, in_features]`` (and the target's unit vector, ``bearing_at``)."""
        x = inputs[0] if len(inputs) == 1 else torch.cat(inputs, dim=-1)
        if self.bearing_at is None:
            return x
        rel = x[..., self.bearing_at : self.bearing_at + 2]
        return torch.cat([x, rel / rel.norm(dim=-1, keepdim=True).clamp(min=1e-12)], dim=-1)

    def extra_repr(self) -> str:
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, hidden={self.hidden}, "
            f"depth={self.depth}, residual={self.residual}, bearing_at={self.bearing_at}"
        )


class DuelingHead(nn.Module):
    """Dueling aggregation (Wang et al. 2016): ``Q(s, .) = V(s) + A(s, .) - mean_a A(s, a)``.

    Shape contract: ``h [*B, in_features] -> Q [*B, num_actions]``; ``V`` is a linear map to ``[*B, 1]``
    and ``A`` a linear map to ``[*B, num_actions]`` of the same features.
    """

    def __init__(self, in_features: int, num_actions: int) -> None:
        super().__init__()
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        self.value = nn.Linear(in_features, 1)
        self.advantage = nn.Linear(in_features, num_actions)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        """Return ``V(h) + A(h) - A(h).mean(-1, keepdim=True)`` with shape ``[*B, num_actions]``."""
        adv = self.advantage(h)
        return self.value(h) + adv - adv.mean(dim=-1, keepdim=True)


class DuelingQNet(nn.Module):
    """Dueling Q-network on a residual-like trunk (used by D3QN, dueling double DQN).

    TorchRL 0.14 only ships ``DuelingCnnDQNet`` (pixel inputs) and no dueling MLP, hence this module:
    a :class:`ResidualMLP` trunk without output layer (``[*B, in_features] -> [*B, hidden]``) followed by
    a :class:`DuelingHead` (``-> [*B, num_actions]``). ``forward(*inputs)`` concatenates its inputs on the
    last dim like :class:`ResidualMLP`.
    """

    def __init__(
        self,
        in_features: int,
        num_actions: int,
        hidden: int = 256,
        depth: int = 3,
        residual: bool = True,
        activation: type[nn.Module] = nn.ReLU,
        bearing_at: int | None = None,
    ) -> None:
        super().__init__()
        self.trunk = ResidualMLP(
            in_features, None, hidden=hidden, depth=depth, residual=residual, activation=activation,
            bearing_at=bearing_at,
        )  # fmt: skip
        self.head = DuelingHead(hidden, num_actions)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Return ``Q(s, .)`` of shape ``[*B, num_actions]``."""
        return self.head(self.trunk(*inputs))
