"""Network builders shared by the actor, the critic and the internal model.

The forward passes call ``F.linear`` on the layers' parameters directly instead of
going through ``nn.Sequential``: same math, less Python per layer (this matters for the
paper's tiny networks, where the per-call overhead is most of the time).

Critic architecture (paper section 4.1)::

    state  s --[state_hidden, ReLU]--> h_s  (paper: 20, 20)
    action a --[action_hidden, ReLU]-> h_a  (paper: 20)
    concat(h_s, h_a) --[merged_hidden, ReLU]--> linear --> out (1 for Q)

With ``state_hidden=[]`` and ``action_hidden=[]`` the two paths are the identity and the
network is the plain ``concat(s, a) -> merged_hidden -> out`` critic of SB3/TD3; the
paper's critic is ``merged_hidden=[]`` (the two paths are merged by one linear layer).
The internal model uses the same class with ``out_dim = obs_dim``.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn


def _layers(in_dim: int, sizes: Sequence[int]) -> nn.ModuleList:
    dims = [in_dim, *sizes]
    return nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))


def _relu_stack(x: torch.Tensor, layers: nn.ModuleList) -> torch.Tensor:
    for layer in layers:
        x = torch.relu(F.linear(x, layer.weight, layer.bias))
    return x


class Actor(nn.Module):
    """obs -> hidden (ReLU) -> act_dim with tanh: actions in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (150, 100)):
        super().__init__()
        self.hidden = _layers(obs_dim, hidden)
        self.out = nn.Linear(hidden[-1] if hidden else obs_dim, act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = _relu_stack(obs, self.hidden)
        return torch.tanh(F.linear(h, self.out.weight, self.out.bias))


class TwoPathNet(nn.Module):
    """The critic's architecture: a state path and an action path merged to ``out_dim``."""

    def __init__(self, obs_dim: int, act_dim: int, out_dim: int = 1,
                 state_hidden: Sequence[int] = (20, 20), action_hidden: Sequence[int] = (20,),
                 merged_hidden: Sequence[int] = ()):
        super().__init__()
        self.state_path = _layers(obs_dim, state_hidden)
        self.action_path = _layers(act_dim, action_hidden)
        merged_in = (state_hidden[-1] if state_hidden else obs_dim) + (
            action_hidden[-1] if action_hidden else act_dim)
        self.merged = _layers(merged_in, merged_hidden)
        self.out = nn.Linear(merged_hidden[-1] if merged_hidden else merged_in, out_dim)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        h = torch.cat((_relu_stack(obs, self.state_path), _relu_stack(act, self.action_path)), dim=-1)
        h = _relu_stack(h, self.merged)
        return F.linear(h, self.out.weight, self.out.bias)


class Critic(TwoPathNet):
    """Q(s, a): a :class:`TwoPathNet` with one output, returned with shape ``(batch,)``."""

    def __init__(self, obs_dim: int, act_dim: int, state_hidden: Sequence[int] = (20, 20),
                 action_hidden: Sequence[int] = (20,), merged_hidden: Sequence[int] = ()):
        super().__init__(obs_dim, act_dim, 1, state_hidden, action_hidden, merged_hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return super().forward(obs, act).squeeze(-1)


__all__ = ["Actor", "Critic", "TwoPathNet"]
