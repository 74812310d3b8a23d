"""Tests of the formation renderer (ftform_env.render, Pillow ImageDraw + pygame)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PIL.ImageDraw")

from gymnasium.error import DependencyNotInstalled  # noqa: E402

from ftform_env import hmas_formation_v0, palette, wmr_formation_v0  # noqa: E402
from ftform_env.render import HumanWindow, formation_bounds, render_formation, world_to_pixel  # noqa: E402

BOUNDS = (-2.0, 2.0, -2.0, 2.0)  # 480 px / 4 m = 120 px per metre
SIZE = (480, 480)


def at(frame, xy, bounds=BOUNDS):
    """Colour of the pixel holding world point ``xy``."""
    r, c = world_to_pixel(xy, bounds, frame.shape[:2])
    return tuple(int(v) for v in frame[r, c])


def mask(frame, color):
    return np.all(frame == np.asarray(color, dtype=np.uint8), axis=-1)


def draw(**kw):
    kw.setdefault("bounds", BOUNDS)
    kw.setdefault("size", SIZE)
    return render_formation(**kw)


def scene(n=4, t_len=120, seed=0):
    rng = np.random.default_rng(seed)
    ang = np.arange(n) * 2 * np.pi / n
    slots = 0.8 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    pos = slots + rng.normal(0.0, 0.1, (n, 2))
    s = np.linspace(0.0, 1.0, t_len)[:, None, None]
    return dict(positions=pos, headings=ang + 0.3, leader=np.zeros(2), leader_heading=0.4, slots=slots,
                edges=[(j, (j + 1) % n) for j in range(n)] + [(1, 0)], pinned=[0],
                trails=(pos - 0.7)[None] * (1 - s) + pos[None] * s,
                leader_trail=np.stack([np.linspace(-0.7, 0.0, t_len)] * 2, axis=1))


# ---------------------------------------------------------------- frames
def test_frame_shape_dtype_and_a_fresh_writable_array():
    f = render_formation(**scene(), size=(300, 420))
    assert f.shape == (300, 420, 3) and f.dtype == np.uint8 and f.flags.writeable and f.flags.c_contiguous
    g = render_formation(**scene(), size=(300, 420))
    assert f is not g and not np.shares_memory(f, g)


def test_world_to_pixel_keeps_the_aspect_and_centres_the_view():
    # 4 m x 2 m into 480 x 480: 120 px/m on both axes, the y range padded symmetrically
    assert world_to_pixel((0.0, 0.0), (-2, 2, -1, 1), SIZE) == (240, 240)
    assert world_to_pixel((-2.0 + 1e-9, 0.0), (-2, 2, -1, 1), SIZE) == (240, 0)
    assert world_to_pixel((0.0, 1.0 - 1e-9), (-2, 2, -1, 1), SIZE) == (120, 240)
    with pytest.raises(ValueError, match="bounds"):
        world_to_pixel((0, 0), (1, 1, 0, 1))


def test_followers_and_leader_at_their_pixels_in_the_palette_colours():
    pos = np.array([[-1.2, 0.7], [0.9, -0.6], [1.1, 1.1], [-0.3, -1.3]])
    f = draw(positions=pos, leader=(0.2, 0.3))
    for i, p in enumerate(pos):
        assert at(f, p) == palette.follower(i)
        assert at(f, p + (0.05, 0.05)) == palette.follower(i)  # a disk of 0.08 m
        assert at(f, p + (0.2, 0.0)) != palette.follower(i)  # ... and no bigger
    assert at(f, (0.2, 0.3)) == palette.LEADER
    assert palette.LEADER not in [palette.follower(i) for i in range(30)]
    assert at(f, (1.8, -1.8)) == palette.BACKGROUND
    assert at(f, (0.501, 1.77)) == palette.GRID and at(f, (1.77, -1.501)) == palette.GRID  # 0.5 m grid
    assert at(f, (0.001, 1.77)) == palette.AXIS and at(f, (1.77, -0.001)) == palette.AXIS  # the axes
    for i in range(4):  # only the robots have robot colours
        assert abs(mask(f, palette.follower(i)).sum() - np.pi * 9.6**2) < 0.25 * np.pi * 9.6**2


def test_many_followers_cycle_the_palette():
    ang = np.arange(14) * 2 * np.pi / 14
    pos = 1.5 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    f = draw(positions=pos)
    assert [at(f, p) for p in pos] == [palette.follower(i) for i in range(14)]
    assert at(f, pos[12]) == at(f, pos[0])


def test_deterministic_and_same_seed_same_env_frames():
    assert np.array_equal(draw(**scene()), draw(**scene()))
    assert not np.array_equal(draw(**scene()), draw(**scene(seed=1)))
    frames = []
    for _ in range(2):
        env = wmr_formation_v0.parallel_env(render_mode="rgb_array", max_cycles=50)
        env.reset(seed=3)
        for _ in range(20):
            env.step({a: np.array([0.5, 0.2]) for a in env.agents})
        frames.append(env.render())
    assert np.array_equal(*frames)


def test_trails_follow_their_paths_in_the_lightened_colours():
    t = np.linspace(-1.5, 1.5, 200)
    trails = np.stack([np.stack([t, np.full_like(t, 0.23)], 1), np.stack([np.full_like(t, -0.27), t], 1)], axis=1)
    lt = np.stack([t, 0.73 * np.ones_like(t)], 1)
    pos = trails[-1]
    f = draw(positions=pos, trails=trails, leader=lt[-1], leader_trail=lt)
    for x in (-1.0, 0.1, 0.9):
        assert at(f, (x, 0.23)) == palette.lighten(palette.follower(0))
        assert at(f, (-0.27, x)) == palette.lighten(palette.follower(1))
        assert at(f, (x, 0.73)) == palette.lighten(palette.LEADER)
    g = draw(positions=pos, leader=lt[-1])
    assert at(g, (-1.1, 0.23)) == palette.BACKGROUND
    assert palette.lighten(palette.follower(0)) != palette.follower(0)


def test_trails_skip_non_finite_points():
    t = np.linspace(-1.5, 1.5, 100)
    tr = np.stack([t, np.full_like(t, 0.23)], 1)[:, None, :].copy()
    tr[40:60] = np.nan
    f = draw(positions=tr[-1], trails=tr)
    trail = palette.lighten(palette.follower(0))
    assert at(f, (-1.2, 0.23)) == trail and at(f, (1.2, 0.23)) == trail
    assert at(f, (0.1, 0.23)) == palette.BACKGROUND  # the gap is not bridged


def test_edge_arrows_point_from_source_to_target():
    pos = np.array([[-1.5, 0.23], [1.5, 0.23]])
    f = draw(positions=pos, edges=[(0, 1)])
    assert at(f, (0.1, 0.23)) == palette.EDGE
    edge = mask(f, palette.EDGE)
    r0, c_src = world_to_pixel(pos[0], BOUNDS, SIZE)
    _, c_dst = world_to_pixel(pos[1], BOUNDS, SIZE)
    band = edge[r0 - 6 : r0 + 7]
    assert band[:, c_dst - 20 : c_dst - 12].sum() > 3 * band[:, c_src + 12 : c_src + 20].sum()  # the head
    assert at(draw(positions=pos), (0.1, 0.23)) == palette.BACKGROUND
    assert at(draw(positions=pos, edges=[(0, 0)]), (0.1, 0.23)) == palette.BACKGROUND  # self loops not drawn


def test_reciprocal_edges_are_two_parallel_arrows():
    pos = np.array([[-1.5, 0.23], [1.5, 0.23]])
    one = mask(draw(positions=pos, edges=[(0, 1)]), palette.EDGE)
    two = mask(draw(positions=pos, edges=[(0, 1), (1, 0)]), palette.EDGE)
    _, c = world_to_pixel((0.1, 0.23), BOUNDS, SIZE)
    assert one[:, c].sum() == 1 and two[:, c].sum() == 2
    rows = np.flatnonzero(two[:, c])
    assert 3 <= rows[1] - rows[0] <= 7


def test_pinned_arrows_are_dashed_from_the_leader():
    pos = np.array([[1.5, 0.23]])
    f = draw(positions=pos, leader=(-1.5, 0.23), pinned=[0])
    r, c0 = world_to_pixel((-1.2, 0.23), BOUNDS, SIZE)
    _, c1 = world_to_pixel((1.2, 0.23), BOUNDS, SIZE)
    line = mask(f, palette.PIN_EDGE)[r, c0:c1]
    assert 0.3 < line.mean() < 0.7  # dashes and gaps
    assert not mask(draw(positions=pos, leader=(-1.5, 0.23)), palette.PIN_EDGE).any()
    bool_mask = draw(positions=pos, leader=(-1.5, 0.23), pinned=np.array([True]))
    assert np.array_equal(bool_mask, f)


def test_slots_headings_and_leader_shapes():
    f = draw(positions=[[1.0, 0.23], [1.0, -1.27]], slots=[[-1.0, -0.77], [1.7, 1.7]], headings=[0.0, np.pi / 2],
             leader=(-0.9, 1.23), leader_heading=-np.pi / 2)
    assert at(f, (-1.0, -0.77)) == palette.follower(0)  # the cross's centre
    assert at(f, (-1.0 + 0.02, -0.77 + 0.02)) == palette.follower(0)  # on a diagonal
    assert at(f, (-1.0 + 0.025, -0.77)) == palette.BACKGROUND  # not on an arm
    assert at(f, (1.0 + 0.1, 0.23)) == palette.HEADING  # heading 0: towards +x
    assert at(f, (1.0 - 0.06, 0.23)) == palette.follower(0)
    assert at(f, (1.0, -1.27 + 0.1)) == palette.HEADING  # heading pi/2: towards +y
    assert at(f, (1.0, -1.27 - 0.06)) == palette.follower(1)
    assert at(f, (-0.9, 1.23 - 0.15)) == palette.LEADER  # triangle tip at heading -pi/2
    assert at(f, (-0.9, 1.23 + 0.15)) == palette.BACKGROUND
    g = draw(positions=[[1.0, 0.23]], leader=(-1.0, 1.23))  # no heading: a disk
    assert at(g, (-1.0 + 0.07, 1.23)) == palette.LEADER and at(g, (-1.0 - 0.07, 1.23)) == palette.LEADER


def test_far_or_non_finite_geometry_is_clipped_never_wrapped():
    far = np.array([[0.0, 0.23], [1e9, 0.23], [np.nan, 0.0], [2.5, -1.0]])
    f = draw(positions=far, edges=[(0, 1), (1, 0), (2, 0)])
    assert not mask(f, palette.follower(3)).any()  # outside the bounds: not drawn, not wrapped
    assert at(f, (1.5, 0.23 + 0.02)) == palette.EDGE or at(f, (1.5, 0.23 - 0.02)) == palette.EDGE  # clipped arrow
    assert at(f, (-1.4, 0.23)) == palette.BACKGROUND
    g = render_formation(positions=[[np.inf, 0.0], [0.0, 0.0]], leader=(np.nan, 0.0))  # auto bounds skip them
    assert mask(g, palette.follower(1)).any()


def test_auto_bounds_fit_everything_drawn_and_high_order_states():
    assert formation_bounds(np.array([[0.0, 0.0], [1.0, 3.0]]), None, margin=0.0, pad_m=0.0) == (0.0, 1.0, 0.0, 3.0)
    assert formation_bounds(np.array([[0.0, 0.0]]), margin=0.0, pad_m=0.0) == (-0.5, 0.5, -0.5, 0.5)
    pos = np.array([[10.0, 20.0, 5.0], [13.0, 18.0, -2.0]])  # a third axis is ignored
    f = render_formation(positions=pos, leader=(11.0, 19.0, 0.0))
    b = formation_bounds(pos, (11.0, 19.0), pad_m=0.2)
    assert at(f, pos[0], b) == palette.follower(0) and at(f, pos[1], b) == palette.follower(1)
    assert at(f, (11.0, 19.0), b) == palette.LEADER


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match="edges"):
        draw(positions=np.zeros((2, 2)), edges=[(0, 2)])
    with pytest.raises(ValueError, match="pinned"):
        draw(positions=np.zeros((2, 2)), leader=(0, 0), pinned=[-1])
    with pytest.raises(ValueError, match="slots"):
        draw(positions=np.zeros((2, 2)), slots=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="trails"):
        draw(positions=np.zeros((2, 2)), trails=np.zeros((5, 3, 2)))
    with pytest.raises(ValueError, match="positions"):
        draw(positions=np.zeros((2, 1)))


def test_env_frames_show_every_robot_in_the_palette_colours():
    for mod, n in ((wmr_formation_v0, 3), (hmas_formation_v0, 3)):
        env = mod.parallel_env(render_mode="rgb_array", max_cycles=50)
        env.reset(seed=0)
        for _ in range(10):
            env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
        f = env.render()
        assert f.shape == (480, 480, 3) and f.dtype == np.uint8
        for i in range(n):
            assert mask(f, palette.follower(i)).sum() > 50, (mod.__name__, i)
        assert mask(f, palette.LEADER).sum() > 50
        assert mask(f, palette.EDGE).sum() > 20 and mask(f, palette.PIN_EDGE).sum() > 5


# ---------------------------------------------------------------- dependencies and human mode
def test_no_rendering_library_is_imported_until_a_frame_is_drawn():
    code = ("import sys, numpy as np, ftform_env, ftform_env.render\n"
            "e = ftform_env.wmr_formation_v0.parallel_env(render_mode='rgb_array'); e.reset(seed=0)\n"
            "e.step({a: np.zeros(2) for a in e.agents})\n"
            "bad = [m for m in ('PIL', 'pygame', 'matplotlib', 'torch') if m in sys.modules]\n"
            "e.render(); assert 'PIL' in sys.modules and 'pygame' not in sys.modules\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def test_missing_pillow_raises_dependency_not_installed_with_the_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "PIL.ImageDraw", None)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "ftform\[render\]"'):
        draw(**scene())


def test_human_without_display_warns_once_and_returns_none(monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection via $DISPLAY is Linux/BSD-specific")
    with pytest.raises(RuntimeError, match="needs a display"):
        HumanWindow().show(np.zeros((8, 8, 3), np.uint8))
    env = hmas_formation_v0.parallel_env(render_mode="human")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="display"):
        assert env.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.render() is None
    env.close()


def test_human_without_pygame_raises_dependency_not_installed(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setitem(sys.modules, "pygame", None)
    env = wmr_formation_v0.parallel_env(render_mode="human")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match="pygame is not installed"):
        env.render()


def test_human_window_shows_the_rgb_array_frame(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    kw = dict(max_cycles=50, n_followers=4, topology="ring")
    human, rgb = wmr_formation_v0.parallel_env(render_mode="human", **kw), wmr_formation_v0.parallel_env(render_mode="rgb_array", **kw)
    try:
        for env in (human, rgb):
            env.reset(seed=5)
            for _ in range(5):
                env.step({a: np.array([0.3, 0.1]) for a in env.agents})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert human.render() is None
        shown = pygame.surfarray.array3d(human._viewer.screen).swapaxes(0, 1)
        assert np.array_equal(shown, rgb.render())
    finally:
        human.close()
    assert human._viewer is None and not pygame.display.get_init()


def test_bench_render_runs(capsys):
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_render.py"
    spec = importlib.util.spec_from_file_location("_bench_render", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--repeats", "1"])
    assert "median" in capsys.readouterr().out
