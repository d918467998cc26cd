"""Internal model and intrinsic reward (Algorithm 2): sign, size, variants, checkpoints."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from zrob_imrl.agent import DDPG, AgentError, CheckpointError, Curiosity, InternalModel
from zrob_imrl.config import CuriosityConfig

OBS, ACT = 6, 2


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def transitions(n, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.random(OBS).astype(np.float32), rng.uniform(-1, 1, ACT).astype(np.float32),
             rng.random(OBS).astype(np.float32)) for _ in range(n)]


def memory_error(model, mem):
    """Eq. 7 by hand: sum over the memory of the squared prediction error."""
    total = 0.0
    with torch.no_grad():
        for s, a, s2 in mem:
            p = model(torch.from_numpy(s), torch.from_numpy(a)).double().numpy()
            total += float(np.sum((p - s2.astype(np.float64)) ** 2))
    return total


def test_internal_model_has_the_critics_architecture_with_onset_outputs():
    cur = Curiosity(OBS, ACT)
    m = cur.model
    assert isinstance(m, InternalModel)
    assert [l.out_features for l in m.state_path] == [20, 20]
    assert [l.out_features for l in m.action_path] == [20]
    assert m.out.out_features == OBS
    critic = DDPG(OBS, ACT).critic
    assert [p.shape for p in m.parameters()][:-2] == [p.shape for p in critic.parameters()][:-2]
    assert cur.opt.param_groups[0]["lr"] == 0.0001
    assert cur.predict(np.zeros(OBS), np.zeros(ACT)).shape == (OBS,)
    assert cur.predict(np.zeros((5, OBS)), np.zeros((5, ACT))).shape == (5, OBS)


def test_progress_reward_equals_manual_algorithm_2():
    cur = Curiosity(OBS, ACT, CuriosityConfig(lr=1e-3), seed=1)
    mem = transitions(4)
    for s, a, s2 in mem[:3]:
        cur.reward(s, a, s2)
    # manual: copy model and optimiser, E(p) over all 4, one Adam step on the newest, E(p')
    model = copy.deepcopy(cur.model)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    opt.load_state_dict(copy.deepcopy(cur.opt.state_dict()))
    before = memory_error(model, mem)
    s, a, s2 = (torch.from_numpy(x[None]) for x in mem[3])
    opt.zero_grad()
    (model(s, a) - s2).pow(2).sum().backward()
    opt.step()
    after = memory_error(model, mem)

    r = cur.reward(*mem[3])
    assert cur.last.error_before == pytest.approx(before, rel=1e-6)
    assert cur.last.error_after == pytest.approx(after, rel=1e-6)
    assert r == pytest.approx(before - after, rel=1e-4, abs=1e-9)
    assert cur.last.memory == 4
    for p, q in zip(cur.model.parameters(), model.parameters()):
        assert torch.allclose(p, q)


@pytest.mark.parametrize("seed", range(5))
def test_progress_is_positive_when_the_model_improves(seed):
    # memory = the newest transition only: a small gradient step on it lowers its error
    cur = Curiosity(OBS, ACT, seed=seed)
    (s, a, s2), = transitions(1, seed)
    r = cur.reward(s, a, s2)
    assert cur.last.error_after < cur.last.error_before
    assert r > 0 and r == pytest.approx(cur.last.error_before - cur.last.error_after)
    # repeated steps on the same transition keep improving it
    cur.reset()
    assert all(cur.reward(s, a, s2) > 0 for _ in range(5))


def test_progress_is_negative_when_the_update_hurts_the_memory():
    # N remembered copies of (s, a) -> p0 - d, newest (s, a) -> p0 + d: the update moves the
    # prediction towards p0 + d, which helps the newest but hurts N > 1 others more
    cur = Curiosity(OBS, ACT, seed=0)
    s, a = np.full(OBS, 0.5, np.float32), np.zeros(ACT, np.float32)
    p0 = cur.predict(s, a)
    d = np.full(OBS, 0.1, np.float32)
    for _ in range(4):
        cur.remember(s, a, p0 - d)
    r = cur.reward(s, a, p0 + d)
    assert cur.last.memory == 5
    assert cur.last.surprise == pytest.approx(float(np.sum(d.astype(np.float64) ** 2)), rel=1e-4)
    assert r < 0


def test_surprise_is_the_newest_error_before_the_update():
    cur = Curiosity(OBS, ACT, CuriosityConfig(kind="surprise"), seed=2)
    mem = transitions(3, seed=2)
    cur.reward(*mem[0])
    cur.reward(*mem[1])
    s, a, s2 = mem[2]
    expected = float(np.sum((cur.predict(s, a).astype(np.float64) - s2) ** 2))
    r = cur.reward(s, a, s2)
    assert r == pytest.approx(expected, rel=1e-6) and r > 0
    assert cur.last.error_before > cur.last.surprise  # E(p) also covers the older transitions


def test_none_gives_zero_but_the_model_still_learns():
    cur = Curiosity(OBS, ACT, CuriosityConfig(kind="none"), seed=0)
    w0 = cur.model.out.weight.clone()
    assert cur.reward(*transitions(1)[0]) == 0.0
    assert not torch.equal(w0, cur.model.out.weight)
    with pytest.raises(AgentError):
        Curiosity(OBS, ACT, CuriosityConfig(kind="boredom"))


def test_reset_clears_the_episode_memory():
    cur = Curiosity(OBS, ACT, seed=0)
    mem = transitions(4, seed=3)
    for t in mem[:3]:
        cur.reward(*t)
    assert len(cur) == 3
    cur.reset()
    assert len(cur) == 0
    before = memory_error(cur.model, mem[3:])
    cur.reward(*mem[3])
    assert cur.last.memory == 1 and cur.last.error_before == pytest.approx(before, rel=1e-6)


def test_running_normalisation_divides_by_the_welford_std():
    plain = Curiosity(OBS, ACT, CuriosityConfig(kind="surprise"), seed=4)
    norm = Curiosity(OBS, ACT, CuriosityConfig(kind="surprise", normalize=True), seed=4)
    raws, outs = [], []
    for t in transitions(12, seed=4):
        raws.append(plain.reward(*t))
        outs.append(norm.reward(*t))
    assert [norm.last.raw] == [raws[-1]]
    assert outs[0] == raws[0]  # std undefined for one value: unscaled
    for k in range(1, 12):
        assert outs[k] == pytest.approx(raws[k] / np.std(raws[: k + 1], ddof=1), rel=1e-9)
    assert norm.stats.std == pytest.approx(np.std(raws, ddof=1))


def test_beta_and_combine():
    cur = Curiosity(OBS, ACT, CuriosityConfig(beta=0.25))
    assert cur.beta == 0.25 and cur.combine(-1.0, 2.0) == pytest.approx(-0.5)


def test_save_load_round_trip_is_exact(tmp_path):
    cur = Curiosity(OBS, ACT, CuriosityConfig(normalize=True, lr=1e-3), seed=5)
    mem = transitions(8, seed=5)
    for t in mem[:5]:
        cur.reward(*t)
    path = tmp_path / "cur.ckpt"
    cur.save(path)
    back = Curiosity.load(path)
    assert len(back) == 5 and back.stats.count == cur.stats.count
    a = [cur.reward(*t) for t in mem[5:]]
    b = [back.reward(*t) for t in mem[5:]]
    assert a == b
    assert np.array_equal(cur.predict(*mem[0][:2]), back.predict(*mem[0][:2]))


def test_bad_curiosity_checkpoints(tmp_path):
    with pytest.raises(CheckpointError):
        Curiosity.load(tmp_path / "nope.ckpt")
    ddpg = tmp_path / "ddpg.ckpt"
    DDPG(OBS, ACT).save(ddpg)
    with pytest.raises(CheckpointError, match="expected 'curiosity'"):
        Curiosity.load(ddpg)
    good = tmp_path / "cur.ckpt"
    Curiosity(OBS, ACT).save(good)
    raw = good.read_bytes()
    good.write_bytes(raw[:-10])
    with pytest.raises(CheckpointError, match="corrupt"):
        Curiosity.load(good)


# ------------------------------------------------------- the readings of Algorithm 2


def _same_steps(kind: str, n: int = 4, **cfg):
    """The rewards of ``kind`` and of ``progress`` on the same transitions and model."""
    mem = transitions(n, seed=7)
    ref = Curiosity(OBS, ACT, CuriosityConfig(lr=1e-3), seed=5)
    cur = Curiosity(OBS, ACT, CuriosityConfig(kind=kind, lr=1e-3, **cfg), seed=5)
    return [(cur.reward(*t), ref.reward(*t), cur.last) for t in mem]


def test_progress_literal_is_the_listings_sign():
    # E(p') - E(p): negative exactly where the prose's reading is positive
    for r, progress, last in _same_steps("progress_literal"):
        assert r == pytest.approx(last.error_after - last.error_before)
        assert r == pytest.approx(-progress, rel=1e-9)
    # one transition, one small step: the model improves, so the literal sign is negative
    cur = Curiosity(OBS, ACT, CuriosityConfig(kind="progress_literal"), seed=0)
    assert cur.reward(*transitions(1)[0]) < 0


def test_progress_mean_divides_by_the_memory_and_has_no_step_trend():
    rows = _same_steps("progress_mean", n=5)
    for k, (r, progress, last) in enumerate(rows, 1):
        assert last.memory == k
        assert r == pytest.approx(progress / k, rel=1e-9)
    # the same transition repeated: the summed progress grows with the memory, the mean does not
    s, a, s2 = transitions(1, seed=3)[0]
    summed = Curiosity(OBS, ACT, CuriosityConfig(lr=1e-4), seed=1)
    mean = Curiosity(OBS, ACT, CuriosityConfig(kind="progress_mean", lr=1e-4), seed=1)
    rs = [summed.reward(s, a, s2) for _ in range(12)]
    rm = [mean.reward(s, a, s2) for _ in range(12)]
    assert rs[-1] > 5 * rs[0]                  # summed over 12 identical rows
    assert rm[-1] == pytest.approx(rm[0], rel=0.2)


def test_windowed_progress_by_hand():
    from zrob_imrl.agent.curiosity import windowed_progress

    assert windowed_progress([], 3) == 0.0 and windowed_progress([5.0], 3) == 0.0
    assert windowed_progress([4.0, 2.0], 3) == pytest.approx(2.0)            # w = 1
    assert windowed_progress([9.0, 6.0, 6.0, 3.0, 3.0, 0.0], 3) == pytest.approx(7.0 - 2.0)
    assert windowed_progress([1.0, 9.0, 6.0, 6.0, 3.0, 3.0, 0.0], 3) == pytest.approx(5.0)  # oldest dropped
    assert windowed_progress([0.0, 1.0, 2.0, 3.0], 2) == pytest.approx(0.5 - 2.5)   # rising error: negative


def test_iac_rewards_a_falling_error_across_episodes_and_survives_a_checkpoint(tmp_path):
    # the same transition again and again: its error falls take after take, so iac > 0;
    # the history is not cleared by reset() (it spans episodes) and is checkpointed
    s, a, s2 = transitions(1, seed=4)[0]
    cur = Curiosity(OBS, ACT, CuriosityConfig(kind="iac", window=3, lr=1e-2), seed=2)
    errors = []
    for step in range(8):
        if step == 4:
            cur.reset()
        r = cur.reward(s, a, s2)
        errors.append(cur.last.surprise)
        w = min(3, len(errors) // 2)
        expected = 0.0 if w == 0 else np.mean(errors[-2 * w:-w]) - np.mean(errors[-w:])
        assert r == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert r > 0 and len(cur.history) == 6
    path = tmp_path / "c.pt"
    cur.save(path)
    back = Curiosity.load(path)
    assert back.history == cur.history
    assert back.reward(s, a, s2) == pytest.approx(cur.reward(s, a, s2), rel=1e-12)


def test_reward_equals_the_plain_implementation_bit_for_bit():
    """Algorithm 2 as it was before the speed-ups (lists stacked per call, opt.zero_grad,
    opt.step, module layers): the same rewards, errors and model, bit for bit, over
    episodes longer than the memory's first allocation."""
    fast = Curiosity(11, 3, CuriosityConfig(lr=0.003), seed=4)
    plain = Curiosity.from_state_dict(fast.state_dict())
    model, opt = plain.model, plain.opt

    def predict(S, A):
        h = torch.cat((torch.relu(model.state_path[1](torch.relu(model.state_path[0](S)))),
                       torch.relu(model.action_path[0](A))), dim=-1)
        return model.out(h)

    rng = np.random.default_rng(2)
    for episode in range(3):
        fast.reset()
        memory: list[tuple[np.ndarray, ...]] = []
        for step in range(40):
            s, a = ((rng.random(11) < 0.3) * rng.random(11)).astype(np.float32), rng.uniform(-1, 1, 3).astype(np.float32)
            s2 = ((rng.random(11) < 0.3) * rng.random(11)).astype(np.float32)
            r = fast.reward(s, a, s2)
            memory.append((s, a, s2))
            S, A, S2 = (torch.from_numpy(np.stack(x)) for x in zip(*memory))
            with torch.no_grad():
                rows = (predict(S, A).double() - S2.double()).pow(2).sum(-1)
            before, surprise = float(rows.sum()), float(rows[-1])
            loss = (predict(S[-1:], A[-1:]) - S2[-1:]).pow(2).sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            with torch.no_grad():
                after = float((predict(S, A).double() - S2.double()).pow(2).sum(-1).sum())
            assert (r, fast.last.error_before, fast.last.error_after, fast.last.surprise) == (
                before - after, before, after, surprise), (episode, step)
        assert all(np.array_equal(x, np.stack(y)) for x, y in zip(fast.memory(), zip(*memory)))
    for p, q in zip(fast.model.parameters(), model.parameters()):
        assert torch.equal(p.view(-1).view(torch.int32), q.view(-1).view(torch.int32))
