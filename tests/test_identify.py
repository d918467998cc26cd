"""zrob identify and the stand-in rig: fits from recorded takes only, bad input in one line."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("cma")

from zrob_imrl.calibrate import identification_plans, record_identification  # noqa: E402
from zrob_imrl.cli import main  # noqa: E402
from zrob_imrl.config import load_config, save_config  # noqa: E402
from zrob_imrl.identify import IdentifyError, identify, load_takes  # noqa: E402
from zrob_imrl.rig import SimRig, make_rig  # noqa: E402
from zrob_imrl.standin import RANGES, StandinRig, draw_hidden  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
#: a tiny fit: seconds, not minutes
TINY = ["--restarts", "1", "--evals", "12", "--processes", "1", "--quiet"]


def standin_cfg(seed: int = 3, spread: float = 0.3, **sets):
    extra = [f"{k}={v}" for k, v in sets.items()]
    return load_config(None, ["rig=standin", f"standin.seed={seed}", f"standin.spread={spread}",
                              "sim.jitter=0.001", "sim.param_noise=0.01", *extra])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two recorded stand-in runs of 6 designed takes each: rig seed 3 twice... and seed 4."""
    base = tmp_path_factory.mktemp("id")
    out = {}
    for name, seed in (("a", 3), ("b", 4)):
        cfg = standin_cfg(seed)
        with make_rig(cfg) as rig:
            out[name] = record_identification(rig, cfg, base / name, takes=6)
    return out


def test_standin_draws_away_from_the_defaults_within_the_ranges():
    cfg = standin_cfg(seed=5, spread=1.0)
    h = draw_hidden(cfg)
    assert h == draw_hidden(cfg)                                  # deterministic for a seed
    assert h != draw_hidden(standin_cfg(seed=6, spread=1.0))      # another seed, another rig
    for a in cfg.arms:
        p, q = a.physics, h.arms[a.name]
        for key in ("k", "c"):
            _, lo, hi = RANGES[key]
            assert lo <= getattr(q, key) / getattr(p, key) <= hi and getattr(q, key) != getattr(p, key)
        assert abs(q.phi_rest - p.phi_rest) <= RANGES["phi_rest"][2] and q.phi_rest != p.phi_rest
        assert RANGES["gain"][1] <= h.gains[a.name] <= RANGES["gain"][2]
    assert abs(h.drum.height - cfg.drum.height) <= 0.01 and h.drum.height != cfg.drum.height
    assert 0.0 <= h.latency != cfg.acoustics.latency
    zero = draw_hidden(standin_cfg(seed=5, spread=0.0))
    assert zero.arms["right"] == cfg.arm("right").physics and zero.drum == cfg.drum


def test_standin_takes_are_like_a_real_rigs_and_sound_unlike_the_default():
    cfg = standin_cfg(seed=2, spread=1.0)
    plan = identification_plans(cfg, takes=1)[0]
    take = StandinRig(cfg).perform(plan)
    assert take.hits == [] and set(take.telemetry) == {"take"}    # no ground truth leaves the rig
    assert take.t0 == pytest.approx(-cfg.audio.pre_roll - cfg.audio.latency)
    default = SimRig(cfg).perform(plan).audio
    assert take.audio.shape == default.shape and not np.allclose(take.audio, default, atol=1e-3)
    from zrob_imrl.sim.acoustics import hit_templates

    rig = StandinRig(cfg)
    own, theirs = rig._templates()[0], hit_templates(cfg.acoustics, cfg.audio.sr)[0]
    n = min(len(own), len(theirs))
    assert abs(np.corrcoef(own[:n], theirs[:n])[0, 1]) < 0.5      # another drum, not a copy


@pytest.mark.needs("hydrogen")
def test_shipped_standin_config_records_a_recorded_snare(tmp_path):
    cfg = load_config(ROOT / "configs" / "standin.yaml")
    assert cfg.rig == "standin" and cfg.sim.jitter > 0 and cfg.sim.param_noise > 0
    assert "hydrogen" in cfg.standin.sound
    rig = make_rig(cfg)
    assert isinstance(rig, StandinRig)
    take = rig.perform(identification_plans(cfg, takes=1)[0])
    from zrob_imrl.audio.onsets import detect_onsets

    assert len(detect_onsets(take.audio, take.sr, cfg).times) >= 2  # both arms heard


def test_a_bad_sound_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "c.yaml"
    f.write_text(f"rig: standin\nstandin:\n  sound: {tmp_path / 'missing.flac'}\n")
    assert main(["calibrate", "--identify", "--config", str(f), "--runs-dir", str(tmp_path), *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("zrob calibrate: error: standin.sound")


def test_arm_gain_scales_the_simulated_loudness_and_gain_one_changes_nothing(cfg):
    plan = identification_plans(cfg, takes=1)[0]
    same = SimRig(dataclasses.replace(cfg)).perform(plan).audio
    assert np.array_equal(SimRig(cfg).perform(plan).audio, same)
    loud = load_config(None, ["arms.right.gain=2.0"])
    audio = SimRig(loud).perform(plan).audio
    n = int((cfg.audio.pre_roll + 0.45) * cfg.audio.sr)          # the right arm plays first
    assert np.abs(audio[:n]).max() > 1.7 * np.abs(same[:n]).max()


def test_identification_plans_cover_the_range_and_stay_inside_it(cfg):
    plans = identification_plans(cfg, takes=60)
    assert len(plans) == 60
    for a in cfg.arms:
        fs = [s.f for p in plans for s in p.arm_strokes(a.name)]
        As = [s.A for p in plans for s in p.arm_strokes(a.name)]
        assert a.f_range[0] <= min(fs) < a.f_range[0] + 0.2 and a.f_range[1] - 0.2 < max(fs) <= a.f_range[1]
        assert a.A_range[0] <= min(As) and max(As) <= a.A_range[1]
        assert {len(p.arm_strokes(a.name)) for p in plans} <= {1, 2}
    assert all(p.end <= cfg.pattern.window + 0.2 for p in plans)


def test_identify_fits_and_writes_an_overlay_of_only_the_fitted_keys(runs, tmp_path, capsys):
    out = tmp_path / "fitted.yaml"
    assert main(["identify", str(runs["a"]), "--out", str(out), *TINY]) == 0
    text = capsys.readouterr().out
    assert "e0001_s006" in text and "timing RMS" in text and "k.right" in text   # residuals per take, parameters
    doc = yaml.safe_load(out.read_text())
    assert set(doc) == {"arms", "drum", "acoustics", "audio"}
    assert set(doc["drum"]) == {"height", "k_c"} and set(doc["acoustics"]) == {"latency"}
    for arm in doc["arms"]:
        assert set(arm) == {"name", "gain", "physics"} and set(arm["physics"]) == {"k", "c", "phi_rest"}
    body = out.read_text()
    assert "# zrob identify" in body and body.count("# fitted") == 11 and "the run's config had" in body
    fitted = load_config(out)                                     # loads over the defaults
    assert fitted.arm("left").physics.k == doc["arms"][1]["physics"]["k"]
    assert fitted.audio.latency == fitted.acoustics.latency


def test_identify_uses_only_the_run_directory_not_the_standins_code(runs, tmp_path):
    """The hidden values stay in the rig: identify runs with zrob_imrl.standin unimportable,
    and no file of the run directory holds a drawn value."""
    out = tmp_path / "f.yaml"
    code = textwrap.dedent(f"""
        import sys
        sys.modules["zrob_imrl.standin"] = None      # any import of it now fails
        from zrob_imrl.identify import identify, write_overlay
        fit = identify([{str(runs['a'])!r}], restarts=1, evals=12, processes=1, progress=None)
        write_overlay(fit, {str(out)!r})
        assert "zrob_imrl.standin" not in [m for m, v in sys.modules.items() if v is not None]
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    assert out.exists()
    cfg = load_takes([runs["a"]])[0]
    hidden = draw_hidden(cfg)
    drawn = [hidden.arms[a].k for a in hidden.arms] + [hidden.arms[a].c for a in hidden.arms] + \
            [hidden.arms[a].phi_rest for a in hidden.arms] + list(hidden.gains.values()) + \
            [hidden.drum.height, hidden.drum.k_c, hidden.latency]
    texts = [p.read_bytes() for p in Path(runs["a"]).rglob("*") if p.is_file() and p.suffix != ".flac"]
    import pyarrow.parquet as pq

    numbers = []
    for p in Path(runs["a"]).rglob("*.parquet"):
        for col in pq.read_table(p).to_pylist():
            numbers += [v for v in col.values() if isinstance(v, float)]
    for v in drawn:
        assert all(repr(v).encode() not in t and f"{v:.6g}".encode() not in t for t in texts)
        assert all(abs(v - x) > 1e-12 for x in numbers)


def test_runs_without_recorded_takes_are_one_line_and_nothing_is_written(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    save_config(load_config(), run / "config.yaml")
    out = tmp_path / "fitted.yaml"
    out.write_text("keep: me\n")
    assert main(["identify", str(run), "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no recorded takes" in err[0] and err[0].startswith("zrob identify: error:")
    assert out.read_text() == "keep: me\n"
    assert main(["identify", str(tmp_path / "nowhere"), *TINY]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["identify", str(run), "--out", str(tmp_path), *TINY]) == 2   # --out a directory
    assert "is a directory" in capsys.readouterr().err


def test_takes_of_two_rigs_mixed_are_refused(runs, tmp_path, capsys):
    out = tmp_path / "fitted.yaml"
    assert main(["identify", str(runs["a"]), str(runs["b"]), "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another rig" in err[0] and "standin" in err[0]
    assert not out.exists()
    with pytest.raises(IdentifyError, match="another rig"):
        identify([runs["a"], runs["b"]], restarts=1, evals=5, processes=1, progress=None)


def test_a_fit_that_does_not_converge_prints_residuals_exits_2_and_overwrites_nothing(runs, tmp_path, capsys):
    """Onsets that no stroke can explain (moved 0.2 s): the residuals, one error line, exit 2."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    bad = tmp_path / "bad"
    shutil.copytree(runs["a"], bad)
    for p in (bad / "takes").glob("*.parquet"):
        t = pq.read_table(p)
        moved = [[x + 0.2 for x in row] for row in t.column("onset_times").to_pylist()]
        t = t.set_column(t.schema.get_field_index("onset_times"), "onset_times", pa.array(moved, pa.list_(pa.float64())))
        pq.write_table(t, p)
    out = tmp_path / "fitted.yaml"
    out.write_text("old: overlay\n")
    assert main(["identify", str(bad), "--out", str(out), *TINY]) == 2
    cap = capsys.readouterr()
    assert "e0001_s001" in cap.out                                 # the residuals are shown
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "did not converge" in err[0] and "nothing written" in err[0]
    assert out.read_text() == "old: overlay\n"


def test_fits_in_parallel_processes_agree_with_one_process(runs):
    one = identify([runs["a"]], restarts=2, evals=10, processes=1, progress=None)
    two = identify([runs["a"]], restarts=2, evals=10, processes=2, progress=None)
    assert [r.x for r in one.restarts] == [r.x for r in two.restarts]
    assert one.values == two.values and all(np.isfinite(v) for v in one.spread.values())


def test_calibrate_identify_records_designed_takes_and_fits(tmp_path, capsys):
    f = tmp_path / "standin.yaml"
    f.write_text("rig: standin\nstandin:\n  seed: 7\n  spread: 0.3\n")
    out = tmp_path / "fitted.yaml"
    assert main(["calibrate", "--identify", "--config", str(f), "--takes", "4", "--runs-dir", str(tmp_path / "runs"),
                 "--out", str(out), *TINY]) == 0
    text = capsys.readouterr().out
    (run,) = (tmp_path / "runs").iterdir()
    assert f"recorded 4 takes in {run}" in text and out.exists()
    cfg, takes = load_takes([run])
    assert cfg.rig == "standin" and len(takes) == 4 and all(len(t.strokes) >= 2 for t in takes)
