"""Several seeds' learning as one batched computation (agent.batched), against each seed alone."""

from __future__ import annotations


import numpy as np
import pytest
import torch

from zrob_imrl.agent import DDPG, Curiosity
from zrob_imrl.agent.batched import BatchedSeeds
from zrob_imrl.config import AgentConfig, CuriosityConfig

OBS, ACT = 75, 4


def _pair(seed: int, agent: AgentConfig, cur: CuriosityConfig) -> tuple[DDPG, Curiosity]:
    return DDPG(OBS, ACT, agent, seed=seed), Curiosity(OBS, ACT, cur, seed=seed + 1)


def _tensors(state, prefix=""):
    """Every tensor of a nested state dict, by path."""
    out = {}
    if isinstance(state, dict):
        for k, v in state.items():
            out.update(_tensors(v, f"{prefix}{k}."))
    elif isinstance(state, (list, tuple)):
        for i, v in enumerate(state):
            out.update(_tensors(v, f"{prefix}{i}."))
    elif isinstance(state, torch.Tensor):
        out[prefix] = state
    return out


def _same_state(a, b) -> None:
    ta, tb = _tensors(a), _tensors(b)
    assert ta.keys() == tb.keys()
    bad = [k for k in ta if not torch.equal(ta[k], tb[k])]
    assert not bad, f"{len(bad)} tensors differ, e.g. {bad[:3]}"


@pytest.mark.parametrize("agent, cur, episode", [
    (AgentConfig(), CuriosityConfig(), 12),
    (AgentConfig(warmup_steps=7, gradient_steps=2, noise="gaussian", start_offset=0.5),
     CuriosityConfig(kind="iac", normalize=True, window=3), 9),
])
def test_batched_seeds_step_as_each_seed_alone_bit_for_bit(agent, cur, episode):
    """K = 3 seeds through 30 takes (episode memory reset every ``episode`` takes; from take
    16 seed 1 runs one take behind, so batches of a subset and memories of two lengths
    occur): every action, r_int and loss, and every tensor of the final agents and models
    (Adam moments included), exactly as three single seeds."""
    torch.set_num_threads(1)
    seeds = [3, 11, 12]
    single = [_pair(s, agent, cur) for s in seeds]
    group = [_pair(s, agent, cur) for s in seeds]
    batched = BatchedSeeds([g[0] for g in group], [g[1] for g in group])
    rng = np.random.default_rng(0)
    obs = {k: np.zeros(OBS, np.float32) for k in range(3)}
    obs_b = {k: np.zeros(OBS, np.float32) for k in range(3)}
    takes = {k: 0 for k in range(3)}

    def next_obs():
        return (rng.random(OBS) < 0.15).astype(np.float32) * rng.random(OBS).astype(np.float32)

    for tick in range(31):
        ks = [k for k in range(3) if not (k == 1 and tick == 16) and takes[k] < 30]
        for k in ks:
            if takes[k] % episode == 0:
                for ag, c in (single[k], group[k]):
                    c.reset()
                    ag.reset_noise()
        acts = batched.act(ks, [obs_b[k] for k in ks])
        s2s = [next_obs() for _ in ks]
        r_b = batched.reward(ks, [obs_b[k] for k in ks], acts, s2s)
        for k, a, s2, r in zip(ks, acts, s2s, r_b):
            group[k][0].store(obs_b[k], a, r, s2, False)
        loss_b = batched.update(ks)
        for i, k in enumerate(ks):
            ag, c = single[k]
            a = ag.act(obs[k])
            assert np.array_equal(a, acts[i]), (tick, k)
            r = c.reward(obs[k], a, s2s[i])
            assert r == r_b[i] and c.last == group[k][1].last, (tick, k)
            ag.store(obs[k], a, r, s2s[i], False)
            assert ag.update() == loss_b[i], (tick, k)
            obs[k] = obs_b[k] = s2s[i]
            takes[k] += 1
    assert all(n == 30 for n in takes.values())
    for k in range(3):
        batched.store(k)
        _same_state(single[k][0].state_dict(), group[k][0].state_dict())
        _same_state(single[k][1].state_dict(), group[k][1].state_dict())
        assert single[k][0].rng.bit_generator.state == group[k][0].rng.bit_generator.state
        assert single[k][1].stats.state_dict() == group[k][1].stats.state_dict()


@pytest.mark.parametrize("rows, n_in, n_out", [(64, 4, 20), (64, 100, 4), (64, 40, 1), (25, 4, 20), (3, 75, 20),
                                               (64, 150, 100), (1, 75, 150)])
def test_each_layer_rounds_as_each_seed_on_fresh_copies_forward_and_backward(rows, n_in, n_out):
    """Whichever form ``_linear`` picks for a layout (one ``baddbmm``, F.linear on the stacked
    tensors' slices, or on fresh copies), every seed gets the fresh copies' bits, the
    gradients included, on values other than the trial's."""
    from zrob_imrl.agent.batched import _alone, _linear

    gen = torch.Generator().manual_seed(rows * 1000 + n_in + n_out)
    K = 5
    x, w, b = (torch.randn(shape, generator=gen).requires_grad_()
               for shape in ((K, rows, n_in), (K, n_out, n_in), (K, n_out)))
    g = torch.randn((K, rows, n_out), generator=gen)
    got, want = _linear(x, w, b), _alone(x, w, b)
    assert torch.equal(got, want)
    assert all(torch.equal(p, q) for p, q in zip(torch.autograd.grad(got, (x, w, b), g),
                                                 torch.autograd.grad(want, (x, w, b), g)))


@pytest.mark.parametrize("rows, n_in, n_out", [(64, 4, 20), (64, 100, 4), (64, 40, 1), (25, 4, 20), (3, 75, 20),
                                               (64, 150, 100), (1, 75, 150)])
def test_each_layers_own_backward_is_autograds_on_each_seeds_fresh_copies(rows, n_in, n_out):
    """The learner's steps run each layer without a graph (``_linear_taped``) and go back
    through it with autograd's kernels for the form it runs in (``_linear_back``): the output
    and the gradients of x, w and b are the bits autograd gives each seed on its own copies,
    the sign of a zero included (compared as integers)."""
    from zrob_imrl.agent.batched import _alone, _linear_back, _linear_taped, _summed

    gen = torch.Generator().manual_seed(rows * 1000 + n_in + n_out + 7)
    K = 5
    x, w, b = (torch.randn(shape, generator=gen) for shape in ((K, rows, n_in), (K, n_out, n_in), (K, n_out)))
    g = torch.randn((K, rows, n_out), generator=gen)
    tape: list = []
    with torch.no_grad():
        got = _linear_taped(x, w, b, tape)
        grads: list = []
        dx = _linear_back(g, tape[0], grads, True)
    db, dw = grads
    xa, wa, ba = (t.clone().requires_grad_() for t in (x, w, b))
    want = _alone(xa, wa, ba)
    want_grads = torch.autograd.grad(want, (xa, wa, ba), g)

    def bits(t):
        return t.contiguous().view(torch.int32)

    assert torch.equal(bits(got), bits(want.detach()))
    assert all(torch.equal(bits(p), bits(q)) for p, q in zip((dx, dw, db), want_grads))
    # the engine's sum over the seeds' selections turns -0.0 into +0.0; so does _summed
    z = torch.tensor([-0.0, 1.0])
    assert bits(_summed([z, z]))[0, 0] == 0 and bits(_summed([z]))[0, 0] == bits(torch.tensor(-0.0))
