"""DDPG: update math on hand-checkable cases, noise, determinism, checkpoints, rescaling."""

from __future__ import annotations

import copy
import dataclasses
import math
import os

import gymnasium as gym
import numpy as np
import pytest
import torch

from zrob_imrl.agent import DDPG, AgentError, CheckpointError, OUNoise, save_state, train_on_gym
from zrob_imrl.agent.gym import evaluate
from zrob_imrl.config import AgentConfig
from zrob_imrl.errors import ZRobError


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: threads only add overhead (and nondeterminism)
    yield
    torch.set_num_threads(n)


def linear_critic_cfg(**kw) -> AgentConfig:
    """Both critic paths empty, no merged layers: Q(s, a) = w_s . s + w_a . a + b."""
    return AgentConfig(critic_state_hidden=[], critic_action_hidden=[], **kw)


def set_linear(critic, w_s, w_a, b):
    with torch.no_grad():
        critic.out.weight.copy_(torch.tensor([list(w_s) + list(w_a)], dtype=torch.float32))
        critic.out.bias.fill_(b)


def set_constant_actor(actor, value):
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()
        actor.out.bias.fill_(math.atanh(value))


def fill(agent, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        agent.store(rng.standard_normal(agent.obs_dim), rng.uniform(-1, 1, agent.act_dim),
                    rng.standard_normal(), rng.standard_normal(agent.obs_dim), rng.random() < 0.1)


# ----------------------------------------------------------------------------- math


def test_default_architecture_is_the_papers():
    ag = DDPG(7, 4)
    assert [l.out_features for l in ag.actor.hidden] == [150, 100] and ag.actor.out.out_features == 4
    assert [l.out_features for l in ag.critic.state_path] == [20, 20]
    assert [l.out_features for l in ag.critic.action_path] == [20]
    assert len(ag.critic.merged) == 0 and ag.critic.out.in_features == 40
    assert (ag.cfg.actor_lr, ag.cfg.critic_lr, ag.cfg.tau, ag.cfg.gamma) == (0.001, 0.002, 0.005, 0.99)
    assert ag.actor_opt.param_groups[0]["lr"] == 0.001 and ag.critic_opt.param_groups[0]["lr"] == 0.002


def test_td_target_by_hand():
    ag = DDPG(2, 1, linear_critic_cfg(gamma=0.9))
    set_constant_actor(ag.actor_target, 0.5)                 # mu'(s') = 0.5
    set_linear(ag.critic_target, [1.0, 0.0], [3.0], 0.5)     # Q'(s', a) = s'_0 + 3 a + 0.5
    rew = torch.tensor([1.0, -1.0, 2.0])
    next_obs = torch.tensor([[1.0, 7.0], [1.0, 7.0], [-2.0, 0.0]])
    done = torch.tensor([0.0, 1.0, 0.0])
    # Q' = 1 + 1.5 + 0.5 = 3 for the first two rows, -2 + 1.5 + 0.5 = 0 for the third
    y = ag.td_target(rew, next_obs, done)
    assert torch.allclose(y, torch.tensor([1.0 + 0.9 * 3.0, -1.0, 2.0]), atol=1e-6)


def test_critic_step_minimises_mse_to_the_td_target():
    cfg = linear_critic_cfg(gamma=0.9, batch_size=8, critic_lr=0.01)
    ag = DDPG(2, 1, cfg, seed=3)
    set_constant_actor(ag.actor_target, -0.25)
    set_linear(ag.critic_target, [0.5, -1.0], [2.0], 0.1)
    s, a, r, s2 = np.array([0.3, -0.2]), np.array([0.4]), 1.5, np.array([1.0, 2.0])
    ag.store(s, a, r, s2, False)  # one transition: every batch row is this one
    critic = copy.deepcopy(ag.critic)
    opt = torch.optim.Adam(critic.parameters(), lr=0.01)
    q_next = 0.5 * 1.0 - 1.0 * 2.0 + 2.0 * -0.25 + 0.1        # by hand: -1.9
    y = r + 0.9 * q_next
    q = critic(torch.tensor(s[None], dtype=torch.float32), torch.tensor(a[None], dtype=torch.float32))
    loss = (q - y).pow(2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    out = ag.update()
    assert out["critic_loss"] == pytest.approx(loss.item(), rel=1e-6)
    for p, p_ref in zip(ag.critic.parameters(), critic.parameters()):
        assert torch.allclose(p, p_ref, atol=1e-7)


def test_soft_update_of_both_targets():
    ag = DDPG(3, 2, AgentConfig(tau=0.25, batch_size=4), seed=1)
    with torch.no_grad():  # make targets differ from the online networks
        for p in (*ag.actor_target.parameters(), *ag.critic_target.parameters()):
            p.add_(torch.randn_like(p))
    old_targets = [p.clone() for p in (*ag.actor_target.parameters(), *ag.critic_target.parameters())]
    fill(ag, 10)
    ag.update()
    online = [*ag.actor.parameters(), *ag.critic.parameters()]
    targets = [*ag.actor_target.parameters(), *ag.critic_target.parameters()]
    for t, t_old, p in zip(targets, old_targets, online):
        assert torch.allclose(t, 0.25 * p + 0.75 * t_old, atol=1e-6)
        assert not torch.allclose(t, p)


def test_actor_step_increases_q():
    # fixed linear critic (lr 0): dQ/da = w_a, so the policy must move along w_a
    cfg = linear_critic_cfg(critic_lr=0.0, actor_lr=1e-3, batch_size=16)
    ag = DDPG(2, 2, cfg, seed=0)
    w_a = torch.tensor([1.5, -2.0])
    set_linear(ag.critic, [0.3, 0.1], w_a.tolist(), 0.0)
    s = np.array([0.5, -1.0])
    ag.store(s, np.zeros(2), 0.0, s, False)
    st = torch.tensor(s, dtype=torch.float32)
    with torch.no_grad():
        mu0 = ag.actor(st).clone()
        q0 = ag.critic(st, mu0)
    for _ in range(5):
        ag.update()
    with torch.no_grad():
        mu1 = ag.actor(st)
        q1 = ag.critic(st, mu1)
    assert torch.dot(mu1 - mu0, w_a) > 0
    assert q1 > q0
    # and the critic, with lr 0, did not move
    assert torch.allclose(ag.critic.out.weight[0, 2:], w_a)


def test_terminal_transitions_do_not_bootstrap():
    ag = DDPG(1, 1, linear_critic_cfg(gamma=0.5))
    set_linear(ag.critic_target, [1.0], [0.0], 10.0)
    y = ag.td_target(torch.tensor([1.0, 1.0]), torch.tensor([[0.0], [0.0]]), torch.tensor([1.0, 0.0]))
    assert y.tolist() == pytest.approx([1.0, 6.0])


def test_warmup_and_gradient_steps():
    ag = DDPG(2, 1, AgentConfig(warmup_steps=5, gradient_steps=3, batch_size=2), seed=0)
    fill(ag, 5)
    assert ag.update() == {} and ag.n_updates == 0
    fill(ag, 1)
    out = ag.update()
    assert set(out) == {"critic_loss", "actor_loss", "q"} and ag.n_updates == 3
    assert DDPG(2, 1).update() == {}  # empty buffer


# ---------------------------------------------------------------------------- noise


def test_ou_noise_stationary_statistics():
    sigma, theta = 0.05, 0.15
    ou = OUNoise(4000, sigma, theta)
    rng = np.random.default_rng(0)
    for _ in range(150):  # burn-in: (1 - theta)^150 ~ 1e-11
        ou.sample(rng)
    xs = np.stack([ou.sample(rng) for _ in range(200)])
    var = sigma ** 2 / (theta * (2 - theta))  # exact for the dt = 1 step; 8% above sigma^2/(2 theta)
    assert ou.stationary_variance == pytest.approx(var)
    assert abs(xs.mean()) < 0.05 * math.sqrt(var)
    assert xs.var() == pytest.approx(var, rel=0.03)
    lag1 = np.mean(xs[1:] * xs[:-1]) / xs.var()
    assert lag1 == pytest.approx(1 - theta, abs=0.02)
    ou.reset()
    assert np.all(ou.x == 0.0)


def test_ou_noise_small_dt_tends_to_continuous_variance():
    ou = OUNoise(1, 0.2, 0.15, dt=1e-3)
    assert ou.stationary_variance == pytest.approx(0.2 ** 2 / (2 * 0.15), rel=1e-3)


def test_exploration_noise_kinds_and_reset():
    obs = np.zeros(3)
    quiet = DDPG(3, 2, AgentConfig(noise="none"), seed=0)
    base = quiet.act(obs, explore=False)
    assert np.array_equal(quiet.act(obs), base)
    g = DDPG(3, 2, AgentConfig(noise="gaussian", sigma=0.3), seed=0)
    d = np.stack([g.act(obs) for _ in range(2000)]) - base
    assert d.std() == pytest.approx(0.3, rel=0.1)
    ou = DDPG(3, 2, AgentConfig(noise="ou", sigma=0.05), seed=0)
    ou.act(obs)
    ou.act(obs)
    assert np.any(ou.noise.x != 0)
    ou.reset_noise()
    assert np.all(ou.noise.x == 0)
    with pytest.raises(AgentError):
        DDPG(3, 2, AgentConfig(noise="pink"))


# ---------------------------------------------------------------------- determinism


def _small(**kw) -> AgentConfig:
    return AgentConfig(batch_size=32, actor_hidden=[32, 32], **kw)


def test_same_seed_same_run_and_different_seed_differs():
    r1 = train_on_gym("Pendulum-v1", 250, seed=4, config=_small())
    r2 = train_on_gym("Pendulum-v1", 250, seed=4, config=_small())
    r3 = train_on_gym("Pendulum-v1", 250, seed=5, config=_small())
    assert len(r1) == 1 and r1 == r2
    assert r1 != r3


def test_seed_fixes_networks_and_keeps_global_torch_rng():
    state = torch.get_rng_state()
    a, b, c = DDPG(3, 1, seed=7), DDPG(3, 1, seed=7), DDPG(3, 1, seed=8)
    assert torch.equal(torch.get_rng_state(), state)
    for pa, pb in zip(a.actor.parameters(), b.actor.parameters()):
        assert torch.equal(pa, pb)
    assert not torch.equal(a.actor.out.weight, c.actor.out.weight)
    assert torch.equal(a.actor.out.weight, a.actor_target.out.weight)


# ----------------------------------------------------------------------- checkpoints


def _trained(tmp_path=None, **kw):
    ag = DDPG(3, 2, AgentConfig(batch_size=16, buffer_size=50, warmup_steps=3, **kw), seed=2,
              action_low=[-2.0, 0.0], action_high=[2.0, 5.0])
    rng = np.random.default_rng(9)
    obs = rng.standard_normal(3)
    for _ in range(80):  # wraps the 50-slot buffer
        a = ag.act(obs)
        nxt = rng.standard_normal(3)
        ag.store(obs, a, float(rng.standard_normal()), nxt, False)
        ag.update()
        obs = nxt
    return ag, obs


def _continue(ag, obs, n=20):
    rng = np.random.default_rng(123)
    trace = []
    for _ in range(n):
        a = ag.act(obs)
        nxt = rng.standard_normal(3)
        ag.store(obs, a, float(rng.standard_normal()), nxt, False)
        trace.append((a.tolist(), ag.update()))
        obs = nxt
    return trace


@pytest.mark.parametrize("noise", ["ou", "gaussian"])
def test_save_load_round_trip_is_exact(tmp_path, noise):
    ag, obs = _trained(noise=noise)
    assert ag.buffer.size == 50 and ag.buffer.ptr == 30 and np.any(ag.noise.x != 0) == (noise == "ou")
    path = tmp_path / "agent.ckpt"
    ag.save(path)
    back = DDPG.load(path)
    assert back.steps == ag.steps and back.n_updates == ag.n_updates
    assert back.buffer.ptr == ag.buffer.ptr and np.array_equal(back.buffer.obs, ag.buffer.obs)
    assert dataclasses.asdict(back.cfg) == dataclasses.asdict(ag.cfg)
    t1, t2 = _continue(ag, obs), _continue(back, obs)
    assert t1 == t2  # identical next actions and losses, bit for bit
    for p, q in zip(ag.critic_target.parameters(), back.critic_target.parameters()):
        assert torch.equal(p, q)


def test_crash_mid_save_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    ag, obs = _trained()
    path = tmp_path / "agent.ckpt"
    ag.save(path)
    expected = _continue(DDPG.load(path), obs)
    _continue(ag, obs, 5)  # the agent moves on; its next save crashes before the rename

    def boom(src, dst):
        raise OSError("simulated crash")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="simulated crash"):
        ag.save(path)
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["agent.ckpt"]  # no temp file left behind
    assert _continue(DDPG.load(path), obs) == expected


def test_bad_checkpoints_raise_checkpoint_error(tmp_path):
    ag, _ = _trained()
    good = tmp_path / "good.ckpt"
    ag.save(good)
    raw = good.read_bytes()
    with pytest.raises(CheckpointError, match="not found"):
        DDPG.load(tmp_path / "missing.ckpt")
    cases = {
        "truncated": raw[: len(raw) // 2],
        "flipped": raw[:-100] + bytes([raw[-100] ^ 0xFF]) + raw[-99:],
        "text": b"hello, I am not a checkpoint",
        "empty": b"",
    }
    for name, data in cases.items():
        p = tmp_path / f"{name}.ckpt"
        p.write_bytes(data)
        with pytest.raises(CheckpointError) as info:
            DDPG.load(p)
        assert isinstance(info.value, ZRobError)
    # well-formed file whose content does not fit: wrong kind, wrong shapes
    other = tmp_path / "other.ckpt"
    save_state(other, "curiosity", {"x": 1})
    with pytest.raises(CheckpointError, match="expected 'ddpg'"):
        DDPG.load(other)
    state = ag.state_dict()
    state["actor"]["out.weight"] = torch.zeros(5, 5)
    save_state(other, "ddpg", state)
    with pytest.raises(CheckpointError, match="does not fit"):
        DDPG.load(other)


# -------------------------------------------------------------------------- rescaling


class SkewedEnv(gym.Env):
    """Box actions in [0, 10] x [-3, -1]; records what it is given."""

    def __init__(self):
        self.action_space = gym.spaces.Box(np.array([0.0, -3.0], np.float32), np.array([10.0, -1.0], np.float32))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.seen: list[np.ndarray] = []
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        SkewedEnv.last = self
        self.seen.append(np.array(action))
        self.t += 1
        # reward is highest at action (7, -2.5), i.e. normalised (0.4, -0.5)
        r = -float((action[0] - 7.0) ** 2 / 25 + (action[1] + 2.5) ** 2)
        return np.asarray(action, np.float32) / 10, r, False, self.t >= 20, {}


gym.register("ZRobTestSkewed-v0", entry_point=SkewedEnv)


def test_box_rescaling_on_a_skewed_action_range():
    ag = DDPG(2, 2, action_low=[0.0, -3.0], action_high=[10.0, -1.0])
    assert ag.scale_action(np.array([-1.0, -1.0])).tolist() == [0.0, -3.0]
    assert ag.scale_action(np.array([1.0, 1.0])).tolist() == [10.0, -1.0]
    assert ag.scale_action(np.array([0.0, 0.0])).tolist() == [5.0, -2.0]
    assert np.allclose(ag.unscale_action(np.array([7.0, -2.5])), [0.4, -0.5])

    agent = DDPG.for_spaces(SkewedEnv().observation_space, SkewedEnv().action_space,
                            AgentConfig(warmup_steps=200, batch_size=32, actor_lr=3e-3, critic_lr=3e-3,
                                        noise="gaussian", sigma=0.2), seed=0)
    returns = train_on_gym("ZRobTestSkewed-v0", 1200, seed=0, agent=agent)
    seen = np.stack(SkewedEnv.last.seen)
    low, high = np.array([0.0, -3.0]), np.array([10.0, -1.0])
    assert np.all(seen >= low - 1e-5) and np.all(seen <= high + 1e-5)
    # warm-up actions cover the whole skewed range, not [-1, 1]
    assert seen[:, 0].max() > 8.0 and seen[:, 1].min() < -2.7
    n = agent.buffer.size
    assert np.all(np.abs(agent.buffer.act[:n]) <= 1.0)
    # the stored (normalised) action maps back to what the env received
    assert np.allclose(agent.scale_action(agent.buffer.act[n - 1]), seen[-1], atol=1e-5)
    # and it learns the optimum inside the skewed range
    best = evaluate(agent, "ZRobTestSkewed-v0", episodes=1)[0]
    final = agent.act(np.array([0.7, -0.25]), explore=False)
    assert best > 20 * -0.1, (best, final, returns[-3:])
    assert abs(final[0] - 7.0) < 1.0 and abs(final[1] + 2.5) < 0.3


def test_unbounded_or_bad_action_ranges_are_rejected():
    with pytest.raises(AgentError, match="bounded"):
        DDPG(2, 1, action_low=[-np.inf], action_high=[1.0])
    with pytest.raises(AgentError, match="exceed"):
        DDPG(2, 1, action_low=[1.0], action_high=[1.0])
    with pytest.raises(AgentError):
        DDPG(2, 1).act(np.zeros(3))


def test_in_memory_copy_shares_no_state():
    ag, obs = _trained()
    clone = DDPG.from_state_dict(ag.state_dict())
    t1 = _continue(ag, obs)   # moves ag's networks, Adam moments, buffer, noise and RNG
    t2 = _continue(clone, obs)
    assert t1 == t2


def test_start_offset_spreads_the_seeds_and_leaves_the_random_stream_alone():
    from zrob_imrl.config import AgentConfig

    plain = [DDPG(75, 4, seed=s).start_action for s in range(8)]
    spread = [DDPG(75, 4, AgentConfig(start_offset=0.9), seed=s).start_action for s in range(8)]
    assert max(np.abs(a).max() for a in plain) < 0.2            # the networks' own start: near 0
    assert np.std(np.stack(spread), axis=0).min() > 0.2          # spread over [-0.9, 0.9]^4
    assert all(np.abs(a).max() <= 0.9 + 1e-5 for a in spread)
    again = DDPG(75, 4, AgentConfig(start_offset=0.9), seed=3).start_action
    np.testing.assert_allclose(again, spread[3], atol=1e-6)       # drawn from the seed
    a, b = DDPG(75, 4, AgentConfig(start_offset=0.9), seed=1), DDPG(75, 4, seed=1)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    w = dict(a.actor.named_parameters())
    for name, p in b.actor.named_parameters():
        assert torch.equal(p, w[name]) == (name != "out.bias")    # only the output bias moved


# ------------------------------------------------------ speed-ups, bit for bit


def same_bits(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Equal bit for bit (``torch.equal`` takes -0.0 for 0.0)."""
    return a.dtype == b.dtype and a.shape == b.shape and torch.equal(
        a.reshape(-1).contiguous().view(torch.uint8), b.reshape(-1).contiguous().view(torch.uint8))


def same_state(x, y) -> bool:
    """Nested state dicts equal, tensors bit for bit."""
    if isinstance(x, torch.Tensor):
        return isinstance(y, torch.Tensor) and same_bits(x, y)
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(same_state(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)):
        return type(x) is type(y) and len(x) == len(y) and all(same_state(a, b) for a, b in zip(x, y))
    return x == y


@pytest.mark.parametrize("kind", ["fused", "foreach"])
def test_adam_step_is_opt_step_bit_for_bit(kind):
    from zrob_imrl.agent.adam import adam_step
    from zrob_imrl.agent.nets import TwoPathNet

    torch.manual_seed(0)
    nets = [TwoPathNet(12, 3, 5), None]
    nets[1] = copy.deepcopy(nets[0])
    opts = [torch.optim.Adam(n.parameters(), lr=3e-3, betas=(0.5, 0.99), eps=1e-7, **{kind: True})
            for n in nets]
    gen = torch.Generator().manual_seed(1)
    # entries whose gradient stops, so that their moments decay into subnormal numbers
    # (as those of an onset vector's always-empty bins do in a run)
    dead = [torch.rand(p.shape, generator=gen) < 0.5 for p in nets[0].parameters()]
    for i in range(300):
        grads = [torch.randn(p.shape, generator=gen) * (torch.rand(p.shape, generator=gen) < 0.7)
                 * 10.0 ** -float(torch.randint(0, 6, (), generator=gen)) * ~(d & (i > 170))
                 for p, d in zip(nets[0].parameters(), dead)]
        skip = i == 150  # a parameter without a gradient: both fall back on torch's own step
        for n in nets:
            for j, (p, g) in enumerate(zip(n.parameters(), grads)):
                p.grad = None if (skip and j == 2) else g.clone()
        opts[0].step()
        adam_step(opts[1])
        assert all(same_bits(p, q) for p, q in zip(nets[0].parameters(), nets[1].parameters())), i
    assert same_state(opts[0].state_dict(), opts[1].state_dict())
    subnormal = [((v != 0) & (v.abs() < torch.finfo(v.dtype).tiny)).any().item()
                 for s in opts[1].state.values() for v in (s["exp_avg"],)]
    assert any(subnormal)
    # after a load_state_dict the state tensors are new: adam_step follows them
    opts[1].load_state_dict(copy.deepcopy(opts[0].state_dict()))
    for n in nets:
        for p, g in zip(n.parameters(), grads):
            p.grad = g.clone()
    opts[0].step()
    adam_step(opts[1])
    assert same_state(opts[0].state_dict(), opts[1].state_dict())
    assert all(same_bits(p, q) for p, q in zip(nets[0].parameters(), nets[1].parameters()))



def saved_bytes(obj) -> bytes:
    import io

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


@pytest.mark.parametrize("kind", ["fused", "foreach"])
def test_the_agents_adam_is_torch_optims_from_the_first_step_state_dict_and_all(kind):
    """agent.adam.Adam against torch.optim.Adam: the parameters after every step (the first,
    which makes the state, and one with a parameter without a gradient among them), the
    state_dict to the byte of torch.save, and each one's state_dict loaded into the other."""
    from zrob_imrl.agent.adam import Adam
    from zrob_imrl.agent.nets import TwoPathNet

    torch.manual_seed(0)
    nets = [TwoPathNet(12, 3, 5), None]
    nets[1] = copy.deepcopy(nets[0])
    kw = dict(lr=3e-3, betas=(0.5, 0.99), eps=1e-7, **{kind: True})
    ref, ours = torch.optim.Adam(nets[0].parameters(), **kw), Adam(nets[1].parameters(), **kw)
    assert saved_bytes(ref.state_dict()) == saved_bytes(ours.state_dict())  # before any step
    gen = torch.Generator().manual_seed(1)
    for i in range(60):
        grads = [torch.randn(p.shape, generator=gen) * 10.0 ** -float(torch.randint(0, 6, (), generator=gen))
                 for p in nets[0].parameters()]
        for n in nets:
            for j, (p, g) in enumerate(zip(n.parameters(), grads)):
                # the first two steps leave one parameter without a gradient (no state for it yet)
                p.grad = None if (i < 2 and j == 1) or (i == 30 and j == 3) else g.clone()
        ref.step()
        ours.step()
        assert all(same_bits(p, q) for p, q in zip(nets[0].parameters(), nets[1].parameters())), i
        if i in (0, 1, 2, 30, 59):
            assert saved_bytes(ref.state_dict()) == saved_bytes(ours.state_dict()), i
    ours.zero_grad()
    assert all(p.grad is None for p in nets[1].parameters())
    # each loads the other's checkpoint, and they go on stepping alike
    ref.load_state_dict(copy.deepcopy(ours.state_dict()))
    ours.load_state_dict(copy.deepcopy(ref.state_dict()))
    for n in nets:
        for p, g in zip(n.parameters(), grads):
            p.grad = g.clone()
    ref.step()
    ours.step()
    assert saved_bytes(ref.state_dict()) == saved_bytes(ours.state_dict())
    assert all(same_bits(p, q) for p, q in zip(nets[0].parameters(), nets[1].parameters()))
    with pytest.raises(ValueError, match="size"):
        Adam(list(nets[1].parameters())[:2], **kw).load_state_dict(ref.state_dict())


def test_a_training_process_does_not_import_torch_dynamo(tmp_path):
    """Constructing a torch.optim optimizer imports torch._dynamo (1.3-1.5 s of CPU a
    process); the agent, the internal model, a checkpoint and its resume do without it."""
    import subprocess
    import sys

    code = f"""
import sys
from zrob_imrl.agent import DDPG
from zrob_imrl.agent.curiosity import Curiosity
from zrob_imrl.config import CuriosityConfig
a = DDPG(12, 4, seed=0)
c = Curiosity(12, 4, CuriosityConfig(), seed=0)
import numpy as np
for i in range(70):
    s, act = np.full(12, i / 70, np.float32), np.zeros(4, np.float32)
    a.store(s, act, 0.5, s + 0.1, False)
    c.reward(s, act, s + 0.1)
assert a.update() and a.actor_opt.state and c.opt.state
a.save({str(tmp_path / "a.pt")!r})
c.save({str(tmp_path / "c.pt")!r})
DDPG.load({str(tmp_path / "a.pt")!r}).update()
Curiosity.load({str(tmp_path / "c.pt")!r}).reward(s, act, s)
print("torch._dynamo" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def plain_gradient_step(agent: DDPG):
    """DDPG._gradient_step as it was before the speed-ups: nn.Module layers, opt.zero_grad, opt.step."""
    import torch.nn.functional as F

    def mlp(layers, x):
        for layer in layers:
            x = torch.relu(layer(x))
        return x

    def actor(net, s):
        return torch.tanh(net.out(mlp(net.hidden, s)))

    def critic(net, s, a):
        h = torch.cat((mlp(net.state_path, s), mlp(net.action_path, a)), dim=-1)
        return net.out(mlp(net.merged, h)).squeeze(-1)

    idx = torch.from_numpy(agent.rng.integers(0, agent.buffer.size, agent.cfg.batch_size))
    obs, act, rew, next_obs, done = (torch.from_numpy(a[idx.numpy()]) for a in agent.buffer._arrays)
    with torch.no_grad():
        y = rew + agent.cfg.gamma * (1.0 - done) * critic(agent.critic_target, next_obs,
                                                          actor(agent.actor_target, next_obs))
    q = critic(agent.critic, obs, act)
    critic_loss = F.mse_loss(q, y)
    agent.critic_opt.zero_grad(set_to_none=True)
    critic_loss.backward()
    agent.critic_opt.step()
    actor_loss = -critic(agent.critic, obs, actor(agent.actor, obs)).mean()
    agent.actor_opt.zero_grad(set_to_none=True)
    actor_loss.backward(inputs=list(agent.actor.parameters()))
    agent.actor_opt.step()
    with torch.no_grad():
        for t, p in zip([*agent.actor_target.parameters(), *agent.critic_target.parameters()],
                        [*agent.actor.parameters(), *agent.critic.parameters()]):
            t.lerp_(p, agent.cfg.tau)
    agent.n_updates += 1
    return critic_loss.item(), actor_loss.item(), q.detach().mean().item()


ARCHITECTURES = {
    "paper": {},
    "no hidden layers": dict(actor_hidden=[], critic_state_hidden=[], critic_action_hidden=[]),
    "merged layers": dict(actor_hidden=[30], critic_state_hidden=[16], critic_action_hidden=[],
                          critic_merged_hidden=[24, 12]),
    "wide, odd batch": dict(actor_hidden=[150, 100, 7], critic_action_hidden=[5, 6], batch_size=37),
}


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_gradient_steps_equal_the_plain_implementation_bit_for_bit(arch):
    """DDPG's update (the networks' own backward passes, agent.adam) against autograd's
    backward and torch.optim's Adam on modules, over several architectures."""
    kw = {"batch_size": 48, **ARCHITECTURES[arch]}
    cfg = AgentConfig(buffer_size=200, **{k: v for k, v in kw.items() if k != "critic_merged_hidden"})
    fast = DDPG(9, 3, cfg, seed=3, critic_merged_hidden=kw.get("critic_merged_hidden", ()))
    plain = DDPG.from_state_dict(fast.state_dict())
    rng = np.random.default_rng(5)
    for i in range(250 if arch == "paper" else 90):  # the ring wraps; sparse observations as the onset vectors are
        s = (rng.random(9) < 0.3) * rng.random(9)
        s2 = (rng.random(9) < 0.3) * rng.random(9)
        a, r = rng.uniform(-1, 1, 3), float(rng.standard_normal())
        for ag in (fast, plain):
            ag.store(s, a, r, s2, False)
        got = fast.update()
        want = plain_gradient_step(plain)
        assert (got["critic_loss"], got["actor_loss"], got["q"]) == want, i
    assert same_state(fast.state_dict(), plain.state_dict())
