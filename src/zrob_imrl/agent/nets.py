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

**Gradients without autograd** (:meth:`Actor.taped`, :meth:`TwoPathNet.taped` and their
``backward``): a training step records each layer's input and output in a *tape* during a
forward pass run without a graph, and ``backward`` then calls the kernels autograd calls for
the same graph, with the same operands in the same layout: for a layer ``F.linear(x, w, b)``
(``addmm(b, x, w.t())``) the weight's gradient ``g.t().mm(x)`` (``mm_mat2_backward`` for a
transposed ``w.t()``), the bias's ``g.sum(0)`` (the engine's ``sum_to``), the input's
``g.mm(w)`` (``mm_mat1_backward``), ReLU's ``threshold_backward`` and tanh's
``tanh_backward``, the concatenation's slices; it computes only the gradients the step needs,
as the engine does.  The gradients are autograd's bit for bit (``tests/test_ddpg.py`` and
``tests/test_curiosity.py`` compare whole training steps with the autograd forms) at less than
half the cost on these networks: recording the graph and running the engine's nodes is most
of a backward pass's time when each product is a few microseconds.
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


_threshold_backward = torch.ops.aten.threshold_backward.default
_tanh_backward = torch.ops.aten.tanh_backward.default
#: a layer's (input, output) of a taped forward pass
Tape = list


def _relu_stack_taped(x: torch.Tensor, pairs: Pairs, tape: Tape) -> torch.Tensor:
    """:func:`_relu_stack`, recording each layer's input and output (call without a graph)."""
    for w, b in pairs:
        y = torch.relu(F.linear(x, w, b))
        tape.append((x, y))
        x = y
    return x


def _linear_back(g: torch.Tensor, x: torch.Tensor, w: torch.Tensor, grads: list | None,
                 need_input: bool) -> torch.Tensor | None:
    """Back through ``F.linear(x, w, b)`` (2-D ``x``): appends (dW, db) to ``grads`` if given
    and returns dx if needed, as autograd computes them (module docstring)."""
    if grads is not None:
        grads.append(g.sum(0))          # the bias, before the weight: reversed at the end
        grads.append(g.t().mm(x))
    return g.mm(w) if need_input else None


def _relu_stack_back(g: torch.Tensor, pairs: Pairs, tape: Tape, grads: list | None,
                     need_input: bool) -> torch.Tensor | None:
    """Back through :func:`_relu_stack_taped`: each layer's gradients appended to ``grads``
    (last layer first, bias before weight), and the gradient of the stack's input if needed."""
    for i in range(len(pairs) - 1, -1, -1):
        (w, _), (x, y) = pairs[i], tape[i]
        g = _linear_back(_threshold_backward(g, y, 0), x, w, grads, i > 0 or need_input)
    return g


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

    def taped(self, obs: torch.Tensor) -> tuple[torch.Tensor, Tape]:
        """``forward`` of a batch (2-D ``obs``) and its tape, for :meth:`backward`; call without a graph."""
        hidden, (w, b) = self._wb()
        tape: Tape = []
        h = _relu_stack_taped(obs, hidden, tape)
        a = torch.tanh(F.linear(h, w, b))
        tape.append((h, a))
        return a, tape

    def backward(self, tape: Tape, g_a: torch.Tensor) -> list[torch.Tensor]:
        """The gradients of the parameters (in ``parameters()`` order) given d/d(action)."""
        hidden, (w, _) = self._wb()
        h, a = tape[-1]
        grads: list[torch.Tensor] = []
        g = _linear_back(_tanh_backward(g_a, a), h, w, grads, bool(hidden))
        if hidden:
            _relu_stack_back(g, hidden, tape[:-1], grads, False)
        return grads[::-1]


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

    def taped(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, Tape]:
        """``forward`` of a batch (2-D inputs) and its tape, for :meth:`backward`; call without a graph."""
        state_path, action_path, merged, (w, b) = self._wb()
        ts: Tape = []
        ta: Tape = []
        tm: Tape = []
        hs = _relu_stack_taped(obs, state_path, ts)
        ha = _relu_stack_taped(act, action_path, ta)
        h = _relu_stack_taped(torch.cat((hs, ha), dim=-1), merged, tm)
        return F.linear(h, w, b), [ts, ta, tm, h, hs.shape[-1]]

    def backward(self, tape: Tape, g_out: torch.Tensor, weights: bool = True,
                 wrt_act: bool = False) -> tuple[list[torch.Tensor] | None, torch.Tensor | None]:
        """Given d/d(output): the parameters' gradients (``parameters()`` order; None with
        ``weights=False``) and, with ``wrt_act``, the gradient of ``act``."""
        state_path, action_path, merged, (w, _) = self._wb()
        ts, ta, tm, h, n_s = tape
        grads: list[torch.Tensor] | None = [] if weights else None
        g = _linear_back(g_out, h, w, grads, True)
        g = _relu_stack_back(g, merged, tm, grads, True)
        g_s, g_a = g[:, :n_s], g[:, n_s:]   # the concatenation's slices
        g_act = _relu_stack_back(g_a, action_path, ta, grads, wrt_act) if action_path else (g_a if wrt_act else None)
        if weights:
            _relu_stack_back(g_s, state_path, ts, grads, False)
            return grads[::-1], g_act
        return None, g_act


class Critic(TwoPathNet):
    """Q(s, a): a :class:`TwoPathNet` with one output, returned with shape ``(batch,)``."""

    def __init__(self, obs_dim: int, act_dim: int, state_hidden: Sequence[int] = (20, 20),
                 action_hidden: Sequence[int] = (20,), merged_hidden: Sequence[int] = ()):
        super().__init__(obs_dim, act_dim, 1, state_hidden, action_hidden, merged_hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return super().forward(obs, act).squeeze(-1)

    def taped(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, Tape]:
        q, tape = super().taped(obs, act)
        return q.squeeze(-1), tape

    def backward(self, tape: Tape, g_q: torch.Tensor, weights: bool = True,
                 wrt_act: bool = False) -> tuple[list[torch.Tensor] | None, torch.Tensor | None]:
        return super().backward(tape, g_q.unsqueeze(-1), weights, wrt_act)


__all__ = ["Actor", "Critic", "Tape", "TwoPathNet"]
