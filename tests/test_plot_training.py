"""zrob plot (the paper's Figs. 12 and 13): where it writes, what it names the files, what it draws."""

from __future__ import annotations

from pathlib import Path

import pytest

from zrob_imrl.cli import main
from zrob_imrl.plots import _pyplot, training_figures, training_plot_name
from zrob_imrl.train import episodic_groups, train

MIDI = Path(__file__).resolve().parent.parent / "midi" / "waltz_3_4.mid"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two intrinsic runs and one extrinsic run of 2 episodes x 2 steps, in one runs/ directory."""
    d = tmp_path_factory.mktemp("runs")
    kw = dict(midi=MIDI, episodes=2, steps=2, quiet=True, overrides=[f"train.runs_dir={d}"])
    return train(intrinsic=True, seed=1, **kw), train(intrinsic=True, seed=2, **kw), train(seed=1, **kw)


def _plot(capsys, *args: str) -> list[Path]:
    assert main(["plot", *args]) == 0
    return [Path(line.removeprefix("plot: ")) for line in capsys.readouterr().out.splitlines()]


def _labels(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_one_run_is_plotted_into_its_directory_under_its_name(runs, capsys):
    a, _, c = runs
    paths = _plot(capsys, str(a.path))
    assert paths == [a.path / f"{a.path.name}-episodic_reward.png", a.path / f"{a.path.name}-intrinsic_reward.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    assert _plot(capsys, str(c.path)) == [c.path / f"{c.path.name}-episodic_reward.png"]  # no r_int to plot
    assert all(p.exists() for p in paths)  # the second plot left the first alone


def test_several_runs_go_to_their_common_parent_named_after_their_groups(runs, capsys, tmp_path):
    a, b, c = runs
    parent = a.path.parent
    ab = _plot(capsys, str(a.path), str(b.path))
    abc = _plot(capsys, str(a.path), str(b.path), str(c.path))
    assert {p.parent for p in ab + abc} == {parent}
    assert ab[0].name.startswith("waltz_3_4-int-2runs-") and ab[0].name.endswith("-episodic_reward.png")
    assert abc[0].name.startswith("waltz_3_4-ext+waltz_3_4-int-3runs-")
    assert len({p.name for p in ab + abc}) == 4 and all(p.exists() for p in ab + abc)
    assert _plot(capsys, str(b.path), str(a.path)) == ab  # the same runs, the same files
    out = _plot(capsys, str(a.path), str(c.path), "--out", str(tmp_path / "figs"))
    assert [p.parent for p in out] == [tmp_path / "figs"] * 2
    assert training_plot_name([a.path], []) == a.path.name


def test_episodic_reward_shows_r_ext_and_one_run_without_a_band(runs):
    figs = training_figures(episodic_groups([runs[0]]))
    fig = figs["episodic_reward"]
    ax = fig.axes[0]
    assert _labels(fig) == ["waltz_3_4 int: r", "waltz_3_4 int: r_ext"]
    assert "one run" in ax.get_title() and "mean and SD" not in ax.get_title()
    assert not ax.collections  # no SD band around a single run
    assert "one run" in figs["intrinsic_reward"].axes[0].get_title(loc="left")
    ext = training_figures(episodic_groups([runs[2]]))
    assert _labels(ext["episodic_reward"]) == ["waltz_3_4 ext: r = r_ext"] and "intrinsic_reward" not in ext
    for f in [*figs.values(), *ext.values()]:
        _pyplot().close(f)


def test_mean_and_sd_only_for_more_than_one_run(runs):
    figs = training_figures(episodic_groups(runs[:2]))
    ax = figs["episodic_reward"].axes[0]
    assert "mean and SD over 2 runs" in ax.get_title()
    assert len(ax.collections) == 2  # the bands of r and r_ext
    assert "mean and SD over 2 runs" in figs["intrinsic_reward"].axes[0].get_title(loc="left")
    mixed = training_figures(episodic_groups(runs))
    assert _labels(mixed["episodic_reward"]) == [
        "waltz_3_4 ext: r = r_ext (one run)", "waltz_3_4 int: r (mean and SD over 2 runs)",
        "waltz_3_4 int: r_ext (mean and SD over 2 runs)"]
    assert "mean and SD over 2 runs" not in mixed["episodic_reward"].axes[0].get_title()
    for f in [*figs.values(), *mixed.values()]:
        _pyplot().close(f)
