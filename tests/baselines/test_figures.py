"""baselines.figures: Figs. 4–9 PNGs, GIF writer, generic study plots, light import."""
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
PIL_Image = pytest.importorskip("PIL.Image")

from baselines import figures  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def synthetic_rollout(T=50, N=3, dt=0.02, seed=0):
    """Numbers of the right shapes: leader on the 0.4 m circle, followers converging
    from an irregular triangle onto an equilateral one, decaying errors, sine disturbances."""
    rng = np.random.default_rng(seed)
    t = np.arange(T + 1) * dt
    w = 0.15 / 0.4
    th = w * t * 10  # a visible arc
    leader = np.stack([0.4 * np.cos(th), 0.4 * np.sin(th), th + np.pi / 2], axis=1)
    ang = 2 * np.pi * np.arange(N) / N
    offsets = 0.2 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    slots = leader[:, None, :2] + offsets[None]
    start = slots[0] + rng.normal(scale=0.15, size=(N, 2))
    decay = np.exp(-t / (t[-1] / 4))[:, None, None]
    xy = slots + (start - slots[0])[None] * decay
    pose = np.zeros((T + 1, N, 5))
    pose[..., :2] = xy
    pose[..., 2] = leader[:, None, 2]
    pose[..., 3] = w
    pose[..., 4] = 0.15
    err = np.concatenate([(start - slots[0])[None] * decay, 0.3 * decay[..., :1] * np.ones((1, N, 1))], axis=-1)
    ts = t[:-1]
    d = np.stack([0.1 * np.sin(2 * ts)[:, None] * np.ones(N), 0.05 * np.cos(3 * ts)[:, None] * np.ones(N)], axis=-1)
    d_hat = d * (1 - np.exp(-ts / 0.2))[:, None, None]
    u = rng.normal(scale=0.3, size=(T, N, 2)) * decay[:-1]
    s = rng.normal(size=(T, N, 2))
    return dict(t=t, pose=pose, leader=leader, slots=slots, tracking_error=err, u=u, d=d, d_hat=d_hat, s=s,
                dt=np.array(dt), diverged=np.array(False))


def assert_png_ok(path):
    assert os.path.isfile(path), path
    with open(path, "rb") as f:
        assert f.read(8) == PNG_MAGIC, path
    with PIL_Image.open(path) as im:
        assert im.format == "PNG"
        w, h = im.size
        assert w > 200 and h > 200, (path, im.size)
        arr = np.asarray(im.convert("RGB"))
    # not one flat colour, and more than a handful of non-background pixels
    assert arr.reshape(-1, 3).std(axis=0).max() > 1.0, path
    background = np.all(arr == arr[0, 0], axis=-1)
    assert (~background).mean() > 0.01, path


def test_plot_all_writes_six_pngs(tmp_path):
    r = synthetic_rollout()
    paths = figures.plot_all(r, tmp_path)
    names = [os.path.basename(p) for p in paths]
    assert names == ["fig4_trajectories.png", "fig5_Xe.png", "fig6_Ye.png", "fig7_Thetae.png",
                     "fig8_inputs.png", "fig9_disturbance_estimates.png"]
    for p in paths:
        assert os.path.dirname(os.path.abspath(p)) == os.path.abspath(tmp_path)
        assert_png_ok(p)


def test_individual_functions_and_names(tmp_path):
    r = synthetic_rollout(N=5)  # more followers than the paper's three: tab10 cycle
    out = tmp_path / "nested" / "dir"
    (p,) = figures.plot_trajectories(r, out, name="traj.png")
    assert p.endswith("traj.png")
    assert_png_ok(p)
    assert len(figures.plot_tracking_errors(r, out)) == 3
    (p,) = figures.plot_inputs(r, out, name="u.png")
    assert_png_ok(p)
    (p,) = figures.plot_disturbances(r, out, name="d.png")
    assert_png_ok(p)


def test_follower_colors_match_paper_and_env_frames():
    from matplotlib.colors import to_hex

    from ftform_env import palette

    assert [figures.follower_color(i) for i in range(3)] == [to_hex(c) for c in ("red", "blue", "cyan")]
    assert figures.LEADER_COLOR == to_hex("green")
    more = [figures.follower_color(i) for i in range(3, 20)]
    assert figures.LEADER_COLOR not in more  # green is the leader's
    assert len(set(more[:9])) == 9
    # the env frames use the same colours (ftform_env.palette, RGB 0..255)
    for i in range(20):
        assert figures.follower_color(i) == to_hex(np.array(palette.follower(i)) / 255)
    assert figures.LEADER_COLOR == to_hex(np.array(palette.LEADER) / 255)
    with pytest.raises(ValueError):
        figures.follower_color(-1)


def test_trajectory_figure_is_drawn_in_paper_colours(tmp_path):
    (p,) = figures.plot_trajectories(synthetic_rollout(), tmp_path)
    arr = np.asarray(PIL_Image.open(p).convert("RGB")).astype(int)
    red = (arr[..., 0] > 200) & (arr[..., 1] < 60) & (arr[..., 2] < 60)
    blue = (arr[..., 2] > 200) & (arr[..., 0] < 60) & (arr[..., 1] < 60)
    cyan = (arr[..., 1] > 200) & (arr[..., 2] > 200) & (arr[..., 0] < 60)
    green = (arr[..., 1] > 100) & (arr[..., 0] < 60) & (arr[..., 2] < 60)
    for mask in (red, blue, cyan, green):
        assert mask.sum() > 30


def test_bad_rollout_rejected(tmp_path):
    r = synthetic_rollout()
    bad = dict(r, pose=r["pose"][:, :, 0])
    with pytest.raises(ValueError):
        figures.plot_trajectories(bad, tmp_path)
    missing = {k: v for k, v in r.items() if k != "d_hat"}
    with pytest.raises(KeyError):
        figures.plot_disturbances(missing, tmp_path)


def test_save_gif_multiframe(tmp_path):
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, size=(7, 32, 40, 3), dtype=np.uint8)
    frames[3] = frames[2]  # identical consecutive frames must not be merged
    path = figures.save_gif(frames, tmp_path / "sub" / "anim.gif", fps=10)
    assert os.path.isfile(path)
    with PIL_Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 7
        assert im.size == (40, 32)
        assert im.info.get("loop") == 0
        assert im.info.get("duration") == 100


@pytest.mark.parametrize("bad", [
    np.zeros((0, 8, 8, 3), np.uint8),
    np.zeros((8, 8, 3), np.uint8),
    np.zeros((2, 8, 8, 4), np.uint8),
    np.zeros((2, 8, 8, 3), np.float64),
    np.zeros((2, 0, 8, 3), np.uint8),
    [],
])
def test_save_gif_rejects_bad_input(tmp_path, bad):
    with pytest.raises(ValueError):
        figures.save_gif(bad, tmp_path / "x.gif")
    assert not (tmp_path / "x.gif").exists()


def test_save_gif_rejects_bad_fps(tmp_path):
    with pytest.raises(ValueError):
        figures.save_gif(np.zeros((2, 8, 8, 3), np.uint8), tmp_path / "x.gif", fps=0)


def test_plot_lines_and_bars(tmp_path):
    x = [1, 10, 100, 1000]
    (p,) = figures.plot_lines(x, {"a": [1, 2, 3, 4], "b": [4, 3, 2, 0.5]}, tmp_path / "lines.png",
                              xlabel="n", ylabel="err [m]", title="study", logx=True, logy=True)
    assert_png_ok(p)
    (p,) = figures.plot_lines(x, {"a": [1, 2, 3, 4]}, tmp_path / "lines2.png", markers=False)
    assert_png_ok(p)
    (p,) = figures.plot_bars(["fixed-time", "PID", "a rather long label"], [1.0, 2.0, 0.5], errors=[0.1, 0.2, 0.05],
                             path=tmp_path / "bars.png", ylabel="settling time [s]", title="bars")
    assert_png_ok(p)
    (p,) = figures.plot_bars(["a", "b"], [1.0, 2.0], path=tmp_path / "bars2.png")
    assert_png_ok(p)
    with pytest.raises(ValueError):
        figures.plot_lines(x, {"a": [1, 2]}, tmp_path / "bad.png")
    with pytest.raises(ValueError):
        figures.plot_bars(["a"], [1.0, 2.0], path=tmp_path / "bad.png")


def test_real_rollout(tmp_path):
    experiments = pytest.importorskip("baselines.experiments")
    r = experiments.run_wmr(duration=0.5, frames_every=10)
    paths = figures.plot_all(r, tmp_path)
    assert len(paths) == 6
    for p in paths:
        assert_png_ok(p)
    gif = figures.save_gif(r["frames"], tmp_path / "rollout.gif")
    with PIL_Image.open(gif) as im:
        assert im.n_frames == len(r["frames"])


def test_import_is_light():
    code = ("import sys, baselines.figures as f; "
            "bad = [m for m in ('matplotlib', 'PIL', 'tqdm') if m in sys.modules]; "
            "assert not bad, bad; assert callable(f.plot_all)")
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
