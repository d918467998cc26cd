"""Network builders shared by the actor, the critic and the internal model.

The forward passes call ``F.linear`` on the layers' parameters directly instead of
going through ``nn.Sequential``: same math, less Python per layer (this matters for the
paper's tiny networks, where the per-call overhead is most of the time).  Each network
keeps its layers' ``(weight, bias)`` pairs in a tuple built at the first forward pass
(:class:`_Net`), so a pass does not look each parameter up through ``nn.Module``'s
attribute machinery (15 us of a 40 us critic pass); the parameters are the same tensors
(``load_state_dict`` copies into them), and a copy or a pickle of the network drops the
tuple and builds its own.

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

import abc

from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn


def _layers(in_dim: int, sizes: Sequence[int]) -> nn.ModuleList:
    dims = [in_dim, *sizes]
    return nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))


Pairs = tuple[tuple[torch.Tensor, torch.Tensor], ...]


def _pairs(layers: Sequence[nn.Linear]) -> Pairs:
    return tuple((layer.weight, layer.bias) for layer in layers)


def _relu_stack(x: torch.Tensor, pairs: Pairs) -> torch.Tensor:
    for w, b in pairs:
        x = torch.relu(F.linear(x, w, b))
    return x


class _Net(nn.Module, abc.ABC):
    """A module whose forward pass reads its parameters from a cached tuple (:meth:`_wb`)."""

    _wb_cache: Any = None

    def _wb(self) -> Any:
        c = self._wb_cache
        if c is None:
            c = self._wb_cache = self._build_wb()
        return c

    @abc.abstractmethod
    def _build_wb(self) -> Any:
        """The forward pass's (weight, bias) pairs, in the network's own layout."""

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state.pop("_wb_cache", None)  # a copy builds its own from its own parameters
        return state

    def _apply(self, fn, recurse: bool = True):  # .to(), .double(), ... may replace parameters
        self._wb_cache = None
        return super()._apply(fn, recurse)


class Actor(_Net):
    """obs -> hidden (ReLU) -> act_dim with tanh: actions in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (150, 100)):
        super().__init__()
        self.hidden = _layers(obs_dim, hidden)
        self.out = nn.Linear(hidden[-1] if hidden else obs_dim, act_dim)

    def _build_wb(self) -> tuple[Pairs, tuple[torch.Tensor, torch.Tensor]]:
        return _pairs(self.hidden), (self.out.weight, self.out.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        hidden, (w, b) = self._wb()
        return torch.tanh(F.linear(_relu_stack(obs, hidden), w, b))


class TwoPathNet(_Net):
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

    def _build_wb(self) -> tuple[Pairs, Pairs, Pairs, tuple[torch.Tensor, torch.Tensor]]:
        return (_pairs(self.state_path), _pairs(self.action_path), _pairs(self.merged),
                (self.out.weight, self.out.bias))

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        state_path, action_path, merged, (w, b) = self._wb()
        h = torch.cat((_relu_stack(obs, state_path), _relu_stack(act, action_path)), dim=-1)
        return F.linear(_relu_stack(h, merged), w, b)


class Critic(TwoPathNet):
    """Q(s, a): a :class:`TwoPathNet` with one output, returned with shape ``(batch,)``."""

    def __init__(self, obs_dim: int, act_dim: int, state_hidden: Sequence[int] = (20, 20),
                 action_hidden: Sequence[int] = (20,), merged_hidden: Sequence[int] = ()):
        super().__init__(obs_dim, act_dim, 1, state_hidden, action_hidden, merged_hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return super().forward(obs, act).squeeze(-1)


__all__ = ["Actor", "Critic", "TwoPathNet"]
