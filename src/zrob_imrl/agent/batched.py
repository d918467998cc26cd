"""K seeds' learning as one batched computation, bit for bit what each seed computes alone.

Several seeds of one (pattern, setting) trained in one process (:mod:`zrob_imrl.group`)
spend most of their learning time in per-call overhead of torch on the paper's tiny
networks.  :class:`BatchedSeeds` holds the K seeds' actors, critics, target networks and
internal models as stacked weights ``(K, out, in)`` and runs each of their three
per-take computations once for all seeds:

- :meth:`BatchedSeeds.act`: the actors' forward pass; each seed's noise from its own generator;
- :meth:`BatchedSeeds.reward`: Algorithm 2 (``E(p)``, one Adam step on the newest
  transition, ``E(p')``); each seed's memory, reward normalisation and history its own;
- :meth:`BatchedSeeds.update`: DDPG's gradient steps; each seed's batch drawn from its own
  buffer with its own generator.

Why the bits are each seed's own: a layer is one ``torch.baddbmm`` over the seeds where
that adds in the same order as the single seed's ``F.linear``, and runs seed by seed on
the stacked weights' slices where it does not (:func:`_linear`).  Which shapes agree
depends on the CPU and its BLAS kernels (on one Intel machine all but one-unit outputs
and products below torch's unblocked ``bmm`` threshold; on an AMD EPYC with AVX-512 far
fewer), so it is not assumed: the first use of each layout is tried once on random
values, forward and backward, and remembered (:func:`_rounds_as_alone`).  A
sum of the seeds' losses gives each seed exactly its own gradient.  The steps compute those
gradients as :mod:`~zrob_imrl.agent.nets` does for one seed: the forward pass runs without a
graph, recording each layer's input, form and output (:func:`_linear_taped`), and the
backward pass calls the kernels autograd calls for that graph (:func:`_linear_back`: for
``baddbmm`` ``x^T bmm g``, the broadcast bias's ``sum_to`` and ``g bmm w``; seed by seed
each ``F.linear``'s; the sums over the seeds' selections that autograd's engine adds):
1.34 against 1.60 CPU ms of learning per seed and take with autograd over the same layers
(``docs/performance.md``).  Adam runs the kernels ``agent.adam`` runs for one seed, on a
list of every seed's slices with each seed's own optimizer state (one list call: fused
Adam on a stacked tensor would not round as it does on each seed's tensor).  The target networks' lerp is elementwise.
``tests/test_batched.py`` checks each piece and whole group runs against single runs.

The seeds' :class:`~zrob_imrl.agent.DDPG` and :class:`~zrob_imrl.agent.Curiosity`
objects keep everything else (buffers, generators, noise, memories, Adam moments, the
counts), so each stays a complete single-seed agent: :meth:`BatchedSeeds.store` copies
the stacked weights back into seed k's own networks (before its checkpoint), and a
checkpoint of it is exactly a single run's.  Between two calls of ``store`` its own
networks are stale; only this object steps them.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from .adam import _SAME_TORCH, adam_kernels, adam_state, plain
from .curiosity import Curiosity
from .ddpg import DDPG
from .errors import AgentError

_ALIGN = 64  # bytes: torch's CPU allocator aligns every tensor it makes to this


def _layout(t: torch.Tensor) -> tuple:
    return tuple(t.shape), t.stride(), t.storage_offset(), t.data_ptr() % _ALIGN, t.dtype


def _like(t: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Random values in a tensor of ``t``'s shape, strides and alignment."""
    pad = _ALIGN // t.element_size()
    span = t.storage_offset() + 1 + sum((n - 1) * s for n, s in zip(t.shape, t.stride()))
    base = torch.randn(span + pad, generator=gen, dtype=t.dtype)
    shift = ((t.data_ptr() - base.data_ptr()) % _ALIGN) // t.element_size()
    return base.as_strided(t.shape, t.stride(), shift + t.storage_offset()).detach().requires_grad_()


def _batched(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Every seed's layer as one ``baddbmm``."""
    return torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))


def _on_views(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Seed by seed ``F.linear`` on the slices of the stacked tensors, without copies."""
    return torch.stack([F.linear(x[i], w[i], b[i]) for i in range(x.shape[0])])


def _alone(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Seed by seed ``F.linear``, each on its own fresh (aligned) copies, as a single seed
    computes on its own tensors: MKL's sums may depend on where a matrix starts in memory."""
    return torch.stack([F.linear(x[i].clone(), w[i].clone(), b[i].clone()) for i in range(x.shape[0])])


def _rounds_as_alone(form, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> bool:
    """Whether ``form`` gives :func:`_alone`'s bits, forward and backward, for tensors of
    the layout of ``x``, ``w``, ``b``.  Which kernel torch and its BLAS pick (and so the
    order of the additions) depends on the CPU, the shapes, the strides and the alignment,
    never on the values: one trial on random values of the same layout settles it."""
    g = torch.randn((x.shape[0], x.shape[1], w.shape[1]), generator=torch.Generator().manual_seed(1), dtype=x.dtype)
    results = []
    with torch.enable_grad():
        for f in (form, _alone):
            gen = torch.Generator().manual_seed(0)  # the same values for both
            tx, tw, tb = (_like(t, gen) for t in (x, w, b))
            y = f(tx, tw, tb)
            results.append([y.detach(), *torch.autograd.grad(y, (tx, tw, tb), g)])
    return all(torch.equal(a, c) for a, c in zip(*results))


#: layout of a layer's input, weights and bias -> the fastest form that rounds as :func:`_alone`
_FORM: dict[tuple, Any] = {}


def _form(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> Any:
    """The form of a layer of this layout (:func:`_linear`), tried at its first use."""
    key = (_layout(x), _layout(w), _layout(b))
    form = _FORM.get(key)
    if form is None:
        form = _FORM[key] = next((f for f in (_batched, _on_views) if _rounds_as_alone(f, x, w, b)), _alone)
    return form


def _linear(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``F.linear`` of each seed: ``x`` (K, rows, in), ``w`` (K, out, in), ``b`` (K, out).

    One ``baddbmm`` where, on this machine, it adds as each seed's ``F.linear`` does; else
    seed by seed, on the stacked tensors' slices where that rounds as on fresh copies, on
    fresh copies (:func:`_alone`) where it does not.  Tried once per layout
    (:func:`_rounds_as_alone`) and remembered."""
    return _form(x, w, b)(x, w, b)


def _relu_stack(x: torch.Tensor, pairs: Sequence[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    for w, b in pairs:
        x = torch.relu(_linear(x, w, b))
    return x


def actor_forward(layout: Any, obs: torch.Tensor) -> torch.Tensor:
    """:class:`~zrob_imrl.agent.nets.Actor` ``forward`` for stacked weights."""
    hidden, (w, b) = layout
    return torch.tanh(_linear(_relu_stack(obs, hidden), w, b))


def two_path_forward(layout: Any, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """:class:`~zrob_imrl.agent.nets.TwoPathNet` ``forward`` for stacked weights."""
    state_path, action_path, merged, (w, b) = layout
    h = torch.cat((_relu_stack(obs, state_path), _relu_stack(act, action_path)), dim=-1)
    return _linear(_relu_stack(h, merged), w, b)


_threshold_backward = torch.ops.aten.threshold_backward.default
_tanh_backward = torch.ops.aten.tanh_backward.default


def _linear_taped(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, tape: list) -> torch.Tensor:
    """:func:`_linear` without a graph, recording what :func:`_linear_back` needs (for
    :func:`_alone`, the fresh copies the products ran on)."""
    form = _form(x, w, b)
    if form is _alone:
        xs = [x[i].clone() for i in range(x.shape[0])]
        ws = [w[i].clone() for i in range(x.shape[0])]
        tape.append((form, xs, ws))
        return torch.stack([F.linear(xi, wi, b[i].clone()) for i, (xi, wi) in enumerate(zip(xs, ws))])
    tape.append((form, x, w))
    return form(x, w, b)


def _summed(parts: list[torch.Tensor]) -> torch.Tensor:
    """The seeds' gradients of a stacked tensor used seed by seed, as the engine sums them:
    each seed's select adds its slice to zeros elsewhere, so with two seeds or more every
    element has had a zero added (which turns a -0.0 into +0.0, and nothing else)."""
    out = torch.stack(parts)
    return out.add_(0.0) if len(parts) > 1 else out


def _linear_back(g: torch.Tensor, rec: tuple, grads: list | None, need_input: bool) -> torch.Tensor | None:
    """Back through one :func:`_linear_taped` layer with autograd's kernels for its form:
    appends (dW, db) to ``grads`` (bias first) and returns dx if needed.  ``baddbmm``'s
    gradients are ``x^T bmm g`` (seen through the transpose of ``w.transpose(1, 2)``), the
    broadcast bias's ``sum_to``, ``g bmm w``; a seed-by-seed layer's are each seed's
    ``F.linear`` gradients (``agent/nets.py``) on the slices or copies it ran on."""
    form, x, w = rec
    if form is _batched:
        if grads is not None:
            grads.append(g.sum_to_size((g.shape[0], 1, g.shape[2])).squeeze(1))
            grads.append(x.transpose(1, 2).bmm(g).transpose(1, 2))
        return g.bmm(w) if need_input else None
    gs = g.unbind(0)
    xs = x if form is _alone else x.unbind(0)
    ws = w if form is _alone else w.unbind(0)
    if grads is not None:
        grads.append(_summed([gi.sum(0) for gi in gs]))
        grads.append(_summed([gi.t().mm(xi) for gi, xi in zip(gs, xs)]))
    return _summed([gi.mm(wi) for gi, wi in zip(gs, ws)]) if need_input else None


def _relu_stack_taped(x: torch.Tensor, pairs, tape: list) -> torch.Tensor:
    """:func:`_relu_stack` without a graph; each layer's record, then its output, on ``tape``."""
    for w, b in pairs:
        y = torch.relu(_linear_taped(x, w, b, tape))
        tape.append(y)
        x = y
    return x


def _relu_stack_back(g: torch.Tensor, tape: list, grads: list | None, need_input: bool) -> torch.Tensor | None:
    """Back through :func:`_relu_stack_taped`'s layers (its tape: a layer's record, then its output)."""
    n = len(tape) // 2
    for i in range(n - 1, -1, -1):
        rec, y = tape[2 * i], tape[2 * i + 1]
        g = _linear_back(_threshold_backward(g, y, 0), rec, grads, i > 0 or need_input)
    return g


def actor_taped(layout: Any, obs: torch.Tensor) -> tuple[torch.Tensor, list]:
    """:func:`actor_forward` without a graph, and its tape for :func:`actor_back`."""
    hidden, (w, b) = layout
    tape: list = []
    h = _relu_stack_taped(obs, hidden, tape)
    out: list = []
    a = torch.tanh(_linear_taped(h, w, b, out))
    return a, [tape, out[0], a, bool(hidden)]


def actor_back(tape: list, g_a: torch.Tensor) -> list[torch.Tensor]:
    """The gradients of the stacked actor's parameters (``_Stack.params`` order) given d/d(action)."""
    hidden, rec, a, has_hidden = tape
    grads: list[torch.Tensor] = []
    g = _linear_back(_tanh_backward(g_a, a), rec, grads, has_hidden)
    if has_hidden:
        _relu_stack_back(g, hidden, grads, False)
    return grads[::-1]


def two_path_taped(layout: Any, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, list]:
    """:func:`two_path_forward` without a graph, and its tape for :func:`two_path_back`."""
    state_path, action_path, merged, (w, b) = layout
    ts: list = []
    ta: list = []
    tm: list = []
    out: list = []
    hs = _relu_stack_taped(obs, state_path, ts)
    ha = _relu_stack_taped(act, action_path, ta)
    h = _relu_stack_taped(torch.cat((hs, ha), dim=-1), merged, tm)
    y = _linear_taped(h, w, b, out)
    return y, [ts, ta, tm, out[0], hs.shape[-1]]


def two_path_back(tape: list, g_out: torch.Tensor, weights: bool = True,
                  wrt_act: bool = False) -> tuple[list[torch.Tensor] | None, torch.Tensor | None]:
    """Given d/d(output): the stacked parameters' gradients (``_Stack.params`` order; None
    with ``weights=False``) and, with ``wrt_act``, the gradient of ``act``."""
    ts, ta, tm, rec, n_s = tape
    grads: list[torch.Tensor] | None = [] if weights else None
    g = _linear_back(g_out, rec, grads, True)
    g = _relu_stack_back(g, tm, grads, True)
    g_s, g_a = g[..., :n_s], g[..., n_s:]   # the concatenation's slices
    g_act = _relu_stack_back(g_a, ta, grads, wrt_act) if ta else (g_a if wrt_act else None)
    if weights:
        _relu_stack_back(g_s, ts, grads, False)
        return grads[::-1], g_act
    return None, g_act


def _map(tree: Any, fn) -> Any:
    if isinstance(tree, tuple):
        return tuple(_map(t, fn) for t in tree)
    return fn(tree)


class _Stack:
    """One network of K seeds as stacked parameters, laid out as its forward pass reads them."""

    def __init__(self, nets: Sequence[torch.nn.Module]) -> None:
        self.nets = list(nets)
        own = [list(n.parameters()) for n in self.nets]
        shapes = [[tuple(p.shape) for p in ps] for ps in own]
        if any(s != shapes[0] for s in shapes):
            raise AgentError("the seeds of a batched group need networks of one architecture")
        with torch.no_grad():
            self.params = [torch.stack([ps[i].detach() for ps in own]) for i in range(len(own[0]))]
        index = {id(p): i for i, p in enumerate(own[0])}
        self._where = _map(self.nets[0]._build_wb(), lambda t: index[id(t)])
        self.full = self.layout(None)

    def layout(self, idx: torch.Tensor | None) -> Any:
        """The forward pass's (weight, bias) structure over all seeds, or copies of the seeds ``idx``."""
        params = self.params if idx is None else [p.index_select(0, idx) for p in self.params]
        return _map(self._where, lambda i: params[i])

    def slices(self, ks: Sequence[int]) -> list[torch.Tensor]:
        """Seed by seed, each parameter's slice (views of the stacked memory)."""
        return [p.detach()[k] for k in ks for p in self.params]

    def grads(self, ks: Sequence[int]) -> list[torch.Tensor]:
        return [p.grad[k] for k in ks for p in self.params]

    def own(self, ks: Sequence[int]) -> list[torch.Tensor]:
        """Seed by seed, the seeds' own parameters (in the order of :meth:`slices`)."""
        return [p for k in ks for p in self.nets[k].parameters()]

    def set_grads(self, grads: Sequence[torch.Tensor], idx: torch.Tensor | None) -> None:
        """The gradients of the seeds ``idx`` (all: None), as autograd leaves them on the
        stacked parameters: through the selection ``index_add_`` into zeros; otherwise the
        tensor itself, copied to the parameter's strides where it has others (autograd's
        gradient accumulation)."""
        for p, g in zip(self.params, grads, strict=True):
            if idx is not None:
                g = torch.zeros_like(p).index_add_(0, idx, g)
            elif g.stride() != p.stride():
                g = torch.empty_strided(p.shape, p.stride(), dtype=p.dtype).copy_(g)
            p.grad = g

    def store(self, k: int) -> None:
        """Seed k's own network gets its stacked weights."""
        with torch.no_grad():
            for mine, p in zip(self.nets[k].parameters(), self.params):
                mine.copy_(p[k])


class _Adam:
    """The seeds' optimizers of one network, stepped by one kernel call over every seed's
    slices with each seed's own state.  Made at the group's first step of the network (so
    that, as in a single run, an optimizer has no state before its first step); each
    seed's step counters then become views of one tensor, so that one ``add_`` counts
    them all (the same values: integers in float32)."""

    def __init__(self, opts: Sequence[Any], stack: _Stack) -> None:
        self.group, self.stack = opts[0].param_groups[0], stack
        self.states = [[adam_state(o, p) for p in net.parameters()] for o, net in zip(opts, stack.nets)]
        self.steps = torch.tensor([[float(s["step"]) for s in row] for row in self.states], dtype=torch.float32)
        for k, row in enumerate(self.states):
            for i, s in enumerate(row):
                s["step"] = self.steps[k, i]
        self._lists: dict[tuple[int, ...], tuple[list[torch.Tensor], ...]] = {}

    def step(self, ks: Sequence[int]) -> None:
        key = tuple(ks)
        lists = self._lists.get(key)
        if lists is None:
            states = [s for k in ks for s in self.states[k]]
            lists = (self.stack.slices(ks), [s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states],
                     [s["step"] for s in states])
            if len(self._lists) < 4:
                self._lists[key] = lists
        params, exp_avgs, exp_avg_sqs, steps = lists
        with torch.no_grad():
            if len(ks) == len(self.stack.nets):
                self.steps.add_(1)
            else:
                torch._foreach_add_(steps, 1)
        adam_kernels(self.group, params, self.stack.grads(ks), exp_avgs, exp_avg_sqs, steps, counted=True)


def _same(objs: Sequence[Any], what: str) -> None:
    cfgs = [dataclasses.asdict(o.cfg) for o in objs]
    if any(c != cfgs[0] for c in cfgs):
        raise AgentError(f"the seeds of a batched group need one {what} config")


def batchable(agents: Sequence[DDPG], curiosities: Sequence[Curiosity]) -> bool:
    """Whether these seeds' optimizers are ones the batched step reproduces (plain Adam on the
    pinned torch, as :func:`~zrob_imrl.agent.adam.adam_step` steps them)."""
    opts = [o for a in agents for o in (a.actor_opt, a.critic_opt)] + [c.opt for c in curiosities]
    return _SAME_TORCH and all(plain(o) for o in opts)


class BatchedSeeds:
    """The learning of K seeds (their agents and internal models) as one computation."""

    def __init__(self, agents: Sequence[DDPG], curiosities: Sequence[Curiosity]) -> None:
        if not agents or len(agents) != len(curiosities):
            raise AgentError("a batched group needs one agent and one internal model per seed")
        _same(agents, "agent")
        _same(curiosities, "curiosity")
        if not batchable(agents, curiosities):
            raise AgentError("the batched group needs plain Adam on the pinned torch")
        self.agents, self.curiosities = list(agents), list(curiosities)
        self.K = len(agents)
        self.actor = _Stack([a.actor for a in agents])
        self.critic = _Stack([a.critic for a in agents])
        self.actor_target = _Stack([a.actor_target for a in agents])
        self.critic_target = _Stack([a.critic_target for a in agents])
        self.model = _Stack([c.model for c in curiosities])
        self._adams: dict[str, _Adam] = {}
        self._online = self.actor.params + self.critic.params
        self._targets = self.actor_target.params + self.critic_target.params

    def _adam(self, name: str, ks: Sequence[int]) -> None:
        """One Adam step of network ``name`` (actor, critic, model) for the seeds ``ks``."""
        adam = self._adams.get(name)
        if adam is None:
            opts = ([c.opt for c in self.curiosities] if name == "model"
                    else [getattr(a, f"{name}_opt") for a in self.agents])
            adam = self._adams[name] = _Adam(opts, getattr(self, name))
        adam.step(ks)

    def _idx(self, ks: Sequence[int]) -> torch.Tensor | None:
        return None if list(ks) == list(range(self.K)) else torch.tensor(list(ks), dtype=torch.int64)

    def store(self, k: int) -> None:
        """Seed k's own networks (agent and internal model) get their current weights."""
        for s in (self.actor, self.critic, self.actor_target, self.critic_target, self.model):
            s.store(k)

    # ------------------------------------------------------------------ acting

    def act(self, ks: Sequence[int], obs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """``DDPG.act(obs, explore=True)`` of each seed in ``ks``."""
        out: dict[int, np.ndarray] = {}
        policy = []
        for k, o in zip(ks, obs):
            ag = self.agents[k]
            o = ag._obs(o)
            if o.ndim != 1:
                raise AgentError("act(explore=True) takes one observation, not a batch")
            if ag.steps < ag.cfg.warmup_steps:
                out[k] = ag.act(o)  # uniform warm-up action, from the seed's own generator
            else:
                policy.append((k, o))
        if policy:
            sel = [k for k, _ in policy]
            x = torch.from_numpy(np.stack([o for _, o in policy])).unsqueeze(1)
            with torch.no_grad():
                mu = actor_forward(self.actor.layout(self._idx(sel)), x).squeeze(1).numpy()
            for row, k in enumerate(sel):
                out[k] = self.agents[k].add_noise(mu[row])
        return [out[k] for k in ks]

    # ------------------------------------------------------------ Algorithm 2

    def reward(self, ks: Sequence[int], s: Sequence[Any], a: Sequence[Any], s2: Sequence[Any]) -> list[float]:
        """``Curiosity.reward(s, a, s')`` of each seed in ``ks``."""
        for k, x, y, z in zip(ks, s, a, s2):
            self.curiosities[k].remember(x, y, z)
        by_n: dict[int, list[int]] = {}
        for k in ks:  # seeds at one step of an episode have memories of one length
            by_n.setdefault(len(self.curiosities[k]), []).append(k)
        out: dict[int, float] = {}
        for n, group in by_n.items():
            out.update(self._reward(group, n))
        return [out[k] for k in ks]

    def _reward(self, ks: list[int], n: int) -> dict[int, float]:
        curs = [self.curiosities[k] for k in ks]
        S, A, S2, S2d = (torch.stack([c._views[i][:n] for c in curs]) for i in range(4))
        sel = self._idx(ks)
        layout = self.model.layout(sel)
        with torch.no_grad():
            rows = (two_path_forward(layout, S, A).double() - S2d).pow(2).sum(-1)
        before, surprise = rows.sum(-1).tolist(), rows[:, -1].tolist()

        # the step on each seed's newest transition: sum((p(s, a) - s')^2), its gradient
        # 2 (p(s, a) - s') back through the stacked model (autograd's kernels, no graph)
        with torch.no_grad():
            pred, tape = two_path_taped(layout, S[:, -1:], A[:, -1:])
            grads, _ = two_path_back(tape, (pred - S2[:, -1:]) * 2.0)
            self.model.set_grads(grads, sel)
        self._adam("model", ks)

        layout = self.model.layout(sel)  # the selection again: the weights changed
        with torch.no_grad():
            after = (two_path_forward(layout, S, A).double() - S2d).pow(2).sum(-1).sum(-1).tolist()
        return {k: c.conclude(b, e, u) for k, c, b, e, u in zip(ks, curs, before, after, surprise)}

    # ------------------------------------------------------------------ DDPG

    def update(self, ks: Sequence[int]) -> list[dict[str, float]]:
        """``DDPG.update()`` of each seed in ``ks``."""
        learn = [k for k in ks if self._learns(self.agents[k])]
        out: dict[int, dict[str, float]] = {k: {} for k in ks}
        if learn:
            for _ in range(self.agents[learn[0]].cfg.gradient_steps):
                critic_loss, actor_loss, q = self._gradient_step(learn)
            for k, c, a_, q_ in zip(learn, critic_loss, actor_loss, q):
                out[k] = {"critic_loss": c, "actor_loss": a_, "q": q_}
        return [out[k] for k in ks]

    @staticmethod
    def _learns(ag: DDPG) -> bool:
        return not (ag.cfg.gradient_steps == 0 or ag.steps <= ag.cfg.warmup_steps or ag.buffer.size == 0)

    def _gradient_step(self, ks: list[int]) -> tuple[list[float], list[float], list[float]]:
        agents = [self.agents[k] for k in ks]
        batches = []
        for ag in agents:  # each seed's batch from its own generator and buffer
            idx = torch.from_numpy(ag.rng.integers(0, ag.buffer.size, ag.cfg.batch_size))
            batches.append(ag.buffer.sample(idx))
        obs, act, rew, next_obs, done = (torch.stack(f) for f in zip(*batches))
        sel = self._idx(ks)
        actor, critic = self.actor.layout(sel), self.critic.layout(sel)
        gamma = agents[0].cfg.gamma
        with torch.no_grad():  # DDPG.td_target
            q_next = two_path_forward(self.critic_target.layout(sel), next_obs,
                                      actor_forward(self.actor_target.layout(sel), next_obs)).squeeze(-1)
            y = rew + gamma * (1.0 - done) * q_next
        # the gradients of the sums of the seeds' losses (each seed's its own), by autograd's
        # kernels for these graphs without recording them (as agent/nets.py for one seed)
        n = obs.shape[1]
        with torch.no_grad():
            q, tape = two_path_taped(critic, obs, act)
            q = q.squeeze(-1)
            d = q - y
            critic_loss = d.pow(2).mean(1)  # F.mse_loss of each seed
            g_q = (torch.ones_like(d) / n) * (d * 2.0)  # mean's, then pow's backward
            grads, _ = two_path_back(tape, g_q.unsqueeze(-1))
            self.critic.set_grads(grads, sel)
        self._adam("critic", ks)

        critic = self.critic.layout(sel)  # the critic's new weights, as in the single step
        with torch.no_grad():
            a, atape = actor_taped(actor, obs)
            q_pi, ctape = two_path_taped(critic, obs, a)
            actor_loss = -q_pi.squeeze(-1).mean(1)
            g_pi = torch.full_like(q_pi, -1.0) / n  # neg's, then mean's backward
            _, g_a = two_path_back(ctape, g_pi, weights=False, wrt_act=True)
            self.actor.set_grads(actor_back(atape, g_a), sel)
        self._adam("actor", ks)

        with torch.no_grad():  # theta' <- theta' + tau (theta - theta')
            tau = agents[0].cfg.tau
            if sel is None:
                torch._foreach_lerp_(self._targets, self._online, tau)
            else:
                targets = self.actor_target.slices(ks) + self.critic_target.slices(ks)
                online = self.actor.slices(ks) + self.critic.slices(ks)
                torch._foreach_lerp_(targets, online, tau)
        for ag in agents:
            ag.n_updates += 1
        return critic_loss.tolist(), actor_loss.tolist(), q.mean(1).tolist()


__all__ = ["BatchedSeeds", "actor_forward", "batchable", "two_path_forward"]
