"""Tests for the numpy software rasteriser (ftform_env.render)."""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from ftform_env import render as R
from ftform_env.render import (
    AXIS_COLOR,
    BACKGROUND,
    EDGE_COLOR,
    GRID_COLOR,
    HEADING_COLOR,
    LEADER_COLOR,
    PIN_EDGE_COLOR,
    Canvas,
    follower_color,
    render_formation,
    save_png,
    trail_color,
)

BOUNDS = (-2.0, 2.0, -2.0, 2.0)  # 480 px / 4 m = 120 px per metre
SIZE = (480, 480)
RADIUS = 0.08  # -> 9.6 px


def _px(frame: np.ndarray, xy, bounds=BOUNDS) -> tuple[int, ...]:
    """Colour of the pixel containing world point ``xy``."""
    h, w = frame.shape[:2]
    r, c = Canvas(h, w, bounds).world_to_pixel(xy)
    return tuple(int(x) for x in frame[r, c])


def _mask(frame: np.ndarray, color) -> np.ndarray:
    return np.all(frame == np.asarray(color, dtype=np.uint8), axis=-1)


def _read_png(path: Path) -> np.ndarray:
    """Minimal decoder for the files save_png writes (8-bit RGB, filter 0)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    w = h = 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        tag = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])
        assert crc == zlib.crc32(tag + body) & 0xFFFFFFFF
        if tag == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            assert (depth, ctype) == (8, 2)
        elif tag == b"IDAT":
            idat += body
        pos += 12 + length
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert np.all(raw[:, 0] == 0)
    return raw[:, 1:].reshape(h, w, 3)


def _scene(n: int = 4, t_len: int = 120, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    ang = np.arange(n) * 2 * np.pi / n
    slots = 0.8 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    pos = slots + rng.normal(0.0, 0.1, (n, 2))
    s = np.linspace(0.0, 1.0, t_len)[:, None, None]
    trails = (pos - 0.7)[None] * (1 - s) + pos[None] * s
    leader_trail = np.stack([np.linspace(-0.7, 0.0, t_len)] * 2, axis=1)
    return dict(
        positions=pos,
        headings=ang + 0.3,
        leader=np.zeros(2),
        leader_heading=0.4,
        slots=slots,
        edges=[(j, (j + 1) % n) for j in range(n)] + [(1, 0)],
        pinned=[0],
        trails=trails,
        leader_trail=leader_trail,
    )


# --------------------------------------------------------------------------
# frame basics
# --------------------------------------------------------------------------


def test_frame_shape_and_dtype():
    f = render_formation(**_scene())
    assert f.shape == (480, 480, 3) and f.dtype == np.uint8
    f2 = render_formation(**_scene(), size=(240, 320))
    assert f2.shape == (240, 320, 3) and f2.dtype == np.uint8
    c = Canvas(50, 70, (0, 1, 0, 1))
    assert c.image.shape == (50, 70, 3) and c.image.dtype == np.uint8
    assert np.all(c.image == 255)


def test_robot_pixels_have_robot_colour_and_background_elsewhere():
    p = np.array([[0.3, -0.7]])  # off the 0.5 m grid lines
    f = render_formation(p, None, None, bounds=BOUNDS, size=SIZE, robot_radius=RADIUS)
    assert _px(f, p[0]) == follower_color(0)
    assert _px(f, p[0] + [0.05, 0.0]) == follower_color(0)  # inside the 0.08 m disk
    assert _px(f, (1.3, 1.3)) == BACKGROUND
    assert _px(f, (-1.2, 0.9)) == BACKGROUND
    # every robot-coloured pixel lies on the disk, and the disk is filled
    rows, cols = np.nonzero(_mask(f, follower_color(0)))
    centre = Canvas(*SIZE, BOUNDS).to_px(p[0])
    d = np.hypot(cols + 0.5 - centre[0], rows + 0.5 - centre[1])
    r_px = RADIUS * 120
    assert d.max() <= r_px + 0.5
    assert rows.size >= np.pi * (r_px - 1) ** 2
    # nothing but background, grid, axes and the disk (+ its outline)
    allowed = _mask(f, BACKGROUND) | _mask(f, GRID_COLOR) | _mask(f, AXIS_COLOR) | _mask(f, follower_color(0))
    rr, cc = np.nonzero(~allowed)
    assert rr.size > 0  # the outline
    assert np.hypot(cc + 0.5 - centre[0], rr + 0.5 - centre[1]).max() <= r_px + 1.5


def test_followers_get_distinct_palette_colours():
    pos = np.array([[-1.2, 0.3], [-0.2, 0.3], [0.8, 0.3]])
    f = render_formation(pos, None, None, bounds=BOUNDS, size=SIZE)
    got = [_px(f, p) for p in pos]
    assert got == [follower_color(i) for i in range(3)]
    assert len(set(got)) == 3


def test_background_and_grid():
    f = render_formation(np.zeros((0, 2)), None, None, bounds=BOUNDS, size=SIZE)
    # grid every 0.5 m (light grey), axes slightly darker, white between
    assert _px(f, (0.5 + 1e-3, 0.23)) == GRID_COLOR
    assert _px(f, (0.23, -1.5 - 1e-3)) == GRID_COLOR  # row below y = -1.5
    assert _px(f, (1e-3, 0.23)) == AXIS_COLOR
    assert _px(f, (0.23, 0.27)) == BACKGROUND
    assert _mask(f, BACKGROUND).mean() > 0.9


# --------------------------------------------------------------------------
# clipping
# --------------------------------------------------------------------------


def test_out_of_bounds_drawing_is_clipped_not_wrapped():
    c = Canvas(100, 120, (0.0, 1.2, 0.0, 1.0))  # 100 px per metre
    red = (255, 0, 0)
    # disk overlapping the left border, centred 5 px outside
    c.disk((-0.05, 0.5), 0.1, red)
    img = c.image
    assert tuple(img[50, 0]) == red
    assert np.all(img[:, -20:] == 255), "left-border disk wrapped to the right side"
    # disk overlapping the top border
    c2 = Canvas(100, 120, (0.0, 1.2, 0.0, 1.0))
    c2.disk((0.6, 1.03), 0.1, red)
    assert tuple(c2.image[0, 60]) == red
    assert np.all(c2.image[-20:] == 255), "top-border disk wrapped to the bottom"

    # entirely outside, non-finite and absurd inputs: no crash, no pixel
    c3 = Canvas(100, 120, (0.0, 1.2, 0.0, 1.0))
    c3.disk((5.0, 5.0), 0.3, red)
    c3.disk((1e300, -1e300), 1.0, red)
    c3.disk((np.nan, 0.5), 0.1, red)
    c3.disk((0.5, 0.5), np.inf, red)
    c3.line((2.0, 2.0), (3.0, 5.0), red, thickness_px=3)
    c3.line((np.nan, 0.0), (0.5, 0.5), red)
    c3.line((-np.inf, 0.5), (0.5, 0.5), red)
    c3.arrow((-3.0, -3.0), (-2.0, -2.5), red)
    c3.circle((10.0, 10.0), 0.5, red, 3)
    c3.cross((-1.0, -1.0), 9, red)
    c3.polyline(np.array([[2.0, 2.0], [3.0, 2.0], [np.nan, 1.0]]), red)
    c3.triangle((5, 5), (6, 5), (5, 6), red)
    c3.polyline(np.zeros((0, 2)), red)
    c3.segments(np.zeros((0, 2)), np.zeros((0, 2)), red)
    assert np.all(c3.image == 255)

    # a line with far-away endpoints is clipped to the visible part
    c4 = Canvas(100, 120, (0.0, 1.2, 0.0, 1.0))
    c4.line((-1e9, 0.505), (1e9, 0.505), red)
    row = c4.image[49]
    assert np.all(row == np.array(red, np.uint8))
    assert _mask(c4.image, red).sum() == 120
    # a huge disk covers everything, a huge circle nothing visible here
    c5 = Canvas(100, 120, (0.0, 1.2, 0.0, 1.0))
    c5.circle((0.6, 0.5), 1e6, red, 2)
    assert np.all(c5.image == 255)
    c5.disk((0.6, 0.5), 1e9, red)
    assert np.all(_mask(c5.image, red))


def test_robot_outside_explicit_bounds_does_not_wrap():
    xmax = BOUNDS[1]
    pos = np.array([[xmax + 0.04, 0.3], [0.3, BOUNDS[2] - 0.04]])  # half a radius outside
    f = render_formation(pos, np.array([0.0, 0.0]), None, bounds=BOUNDS, size=SIZE)
    rr, cc = np.nonzero(_mask(f, follower_color(0)))
    assert rr.size > 0 and cc.min() >= 480 - 6  # visible sliver at the right edge only
    rr, cc = np.nonzero(_mask(f, follower_color(1)))
    assert rr.size > 0 and rr.min() >= 480 - 6  # sliver at the bottom only
    left = f[:, :8]
    assert not np.any(_mask(left, follower_color(0)))
    top = f[:8]
    assert not np.any(_mask(top, follower_color(1)))


# --------------------------------------------------------------------------
# determinism
# --------------------------------------------------------------------------


def test_deterministic():
    sc = _scene(n=6, t_len=300, seed=3)
    a = render_formation(**sc)
    b = render_formation(**{k: (np.copy(v) if isinstance(v, np.ndarray) else v) for k, v in sc.items()})
    assert a is not b
    assert np.array_equal(a, b)
    # and the inputs were not modified
    sc2 = _scene(n=6, t_len=300, seed=3)
    for k, v in sc.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(v, sc2[k])
    # a different scene gives a different frame
    c = render_formation(**_scene(n=6, t_len=300, seed=4))
    assert not np.array_equal(a, c)


# --------------------------------------------------------------------------
# trails, headings, leader, edges, slots
# --------------------------------------------------------------------------


def test_trail_draws_along_its_path():
    t_len = 60
    xs = np.linspace(-1.5, 1.2, t_len)
    trail = np.stack([xs, np.full(t_len, 0.27)], axis=1)[:, None, :]  # (T, 1, 2)
    pos = trail[-1]
    f = render_formation(pos, None, None, trails=trail, bounds=BOUNDS, size=SIZE)
    for x in (-1.0, -0.3, 0.123, 0.9):
        assert _px(f, (x, 0.27)) == trail_color(0), x
    assert _px(f, (-0.3, 0.40)) == BACKGROUND
    assert _px(f, (-1.8, 0.27)) == BACKGROUND  # before the trail starts
    # thin: one pixel row per column
    col = Canvas(*SIZE, BOUNDS).world_to_pixel((-0.3, 0.27))[1]
    assert _mask(f[:, col : col + 1], trail_color(0)).sum() == 1
    # NaN samples break the trail
    trail_nan = trail.copy()
    trail_nan[25:35] = np.nan
    g = render_formation(pos, None, None, trails=trail_nan, bounds=BOUNDS, size=SIZE)
    x_gap = 0.5 * (xs[27] + xs[31])
    assert _px(g, (x_gap, 0.27)) == BACKGROUND
    assert _px(g, (-1.0, 0.27)) == trail_color(0)


def test_leader_trail_black_and_diagonal_connected():
    t_len = 40
    lt = np.stack([np.linspace(-1.6, 1.1, t_len), np.linspace(-1.3, 1.4, t_len)], axis=1)
    f = render_formation(np.zeros((0, 2)), None, None, leader_trail=lt, bounds=BOUNDS, size=SIZE)
    m = _mask(f, (0, 0, 0))
    rows, cols = np.nonzero(m)
    # a 45-degree line: one pixel per column over its whole extent, no holes
    assert np.unique(cols).size == cols.max() - cols.min() + 1
    assert _px(f, (-0.2, 0.1)) == (0, 0, 0) or _px(f, (-0.2 + 1 / 120, 0.1)) == (0, 0, 0)


def test_heading_line_on_heading_side():
    c = np.array([[0.27, 0.23]])
    r = RADIUS
    east = render_formation(c, np.array([0.0]), None, bounds=BOUNDS, size=SIZE, robot_radius=r)
    assert _px(east, c[0] + [1.4 * r, 0.0]) == HEADING_COLOR
    assert _px(east, c[0] - [1.4 * r, 0.0]) == BACKGROUND
    assert _px(east, c[0] + [0.0, 1.4 * r]) == BACKGROUND
    north = render_formation(c, np.array([np.pi / 2]), None, bounds=BOUNDS, size=SIZE, robot_radius=r)
    assert _px(north, c[0] + [0.0, 1.4 * r]) == HEADING_COLOR
    assert _px(north, c[0] - [0.0, 1.4 * r]) == BACKGROUND
    assert _px(north, c[0] + [1.4 * r, 0.0]) == BACKGROUND
    none = render_formation(c, None, None, bounds=BOUNDS, size=SIZE, robot_radius=r)
    for d in ([1.4 * r, 0.0], [0.0, 1.4 * r]):
        assert _px(none, c[0] + d) == BACKGROUND
    assert not np.any(_mask(none, HEADING_COLOR))
    assert np.any(_mask(east, HEADING_COLOR))


def test_leader_drawn_as_disk_or_triangle():
    ld = np.array([0.27, -0.23])
    r = RADIUS
    disk = render_formation(np.zeros((0, 2)), None, ld, None, bounds=BOUNDS, size=SIZE, robot_radius=r)
    assert _px(disk, ld) == LEADER_COLOR
    assert _px(disk, ld + [0.0, 0.8 * r]) == LEADER_COLOR
    assert _px(disk, ld + [0.0, 2.0 * r]) == BACKGROUND
    east = render_formation(np.zeros((0, 2)), None, ld, 0.0, bounds=BOUNDS, size=SIZE, robot_radius=r)
    assert _px(east, ld) == LEADER_COLOR
    assert _px(east, ld + [1.5 * r, 0.0]) == LEADER_COLOR  # the tip
    assert _px(east, ld - [1.5 * r, 0.0]) == BACKGROUND
    west = render_formation(np.zeros((0, 2)), None, ld, np.pi, bounds=BOUNDS, size=SIZE, robot_radius=r)
    assert _px(west, ld - [1.5 * r, 0.0]) == LEADER_COLOR
    assert _px(west, ld + [1.5 * r, 0.0]) == BACKGROUND
    none = render_formation(np.zeros((0, 2)), None, None, bounds=BOUNDS, size=SIZE)
    assert not np.any(_mask(none, LEADER_COLOR))


def test_edge_arrow_points_from_source_to_target():
    pos = np.array([[-1.0, 0.27], [1.0, 0.27]])
    f = render_formation(pos, None, None, edges=[(0, 1)], bounds=BOUNDS, size=SIZE)
    assert _px(f, (0.0, 0.27)) == EDGE_COLOR
    m = _mask(f, EDGE_COLOR)
    cv = Canvas(*SIZE, BOUNDS)
    col_tail = cv.world_to_pixel((-0.8, 0.27))[1]
    col_head = cv.world_to_pixel((1.0 - RADIUS - 7 / 120, 0.27))[1]  # 5 px behind the tip
    assert m[:, col_tail].sum() == 1
    assert m[:, col_head].sum() >= 3  # the head is wider than the shaft
    # reversed edge puts the head on the other side
    g = render_formation(pos, None, None, edges=[(1, 0)], bounds=BOUNDS, size=SIZE)
    mg = _mask(g, EDGE_COLOR)
    col_head_rev = cv.world_to_pixel((-1.0 + RADIUS + 7 / 120, 0.27))[1]
    assert mg[:, col_head_rev].sum() >= 3
    assert mg[:, cv.world_to_pixel((0.8, 0.27))[1]].sum() == 1
    # reciprocal edges are both visible (two parallel arrows)
    both = render_formation(pos, None, None, edges=[(0, 1), (1, 0)], bounds=BOUNDS, size=SIZE)
    assert _mask(both, EDGE_COLOR)[:, cv.world_to_pixel((0.0, 0.27))[1]].sum() == 2


def test_pinned_edges_dashed_from_leader():
    pos = np.array([[1.0, -0.77]])
    ld = np.array([-1.0, -0.77])
    f = render_formation(pos, None, ld, None, edges=[], pinned=[0], bounds=BOUNDS, size=SIZE)
    cv = Canvas(*SIZE, BOUNDS)
    row = cv.world_to_pixel((0.0, -0.77))[0]
    c0 = cv.world_to_pixel((-0.6, -0.77))[1]
    c1 = cv.world_to_pixel((0.6, -0.77))[1]
    seg = f[row, c0:c1]
    on = np.all(seg == np.array(PIN_EDGE_COLOR, np.uint8), axis=-1)
    off = np.isin(seg.view("V3")[:, 0], np.array([BACKGROUND, GRID_COLOR, AXIS_COLOR], np.uint8).view("V3")[:, 0])
    assert 0.3 < on.mean() < 0.7, "leader -> pinned arrow should be dashed"
    assert on.sum() + off.sum() == seg.shape[0]
    # dashes: several separate runs of 4 px
    starts = np.flatnonzero(on[1:] & ~on[:-1])
    assert starts.size >= 10 and np.all(np.diff(starts) == 8)
    assert not np.any(_mask(f, EDGE_COLOR))
    # not pinned -> no such arrow; boolean masks work as pinned
    g = render_formation(pos, None, ld, None, pinned=[], bounds=BOUNDS, size=SIZE)
    assert not np.any(_mask(g, PIN_EDGE_COLOR))
    h = render_formation(pos, None, ld, None, pinned=np.array([True]), bounds=BOUNDS, size=SIZE)
    assert np.array_equal(f, h)


def test_slots_drawn_as_crosses_in_follower_colour():
    pos = np.array([[-1.0, 0.27], [0.9, -0.77]])
    slots = np.array([[0.77, 0.77], [-0.77, -1.27]])
    f = render_formation(pos, None, None, slots=slots, bounds=BOUNDS, size=SIZE)
    for i in range(2):
        assert _px(f, slots[i]) == follower_color(i)
        # an 'x': the diagonal is drawn, the horizontal arm is not
        d = 2.5 / 120
        assert _px(f, slots[i] + [d, d]) == follower_color(i)
        assert _px(f, slots[i] + [3 * d, 0.0]) == BACKGROUND


def test_high_order_states_and_auto_bounds():
    rng = np.random.default_rng(2)
    pos4 = np.concatenate([rng.uniform(-3, 5, (5, 2)), rng.normal(size=(5, 2))], axis=1)
    slots4 = pos4 + 0.3
    tr = np.repeat(pos4[None], 10, axis=0) + np.linspace(-1, 0, 10)[:, None, None]
    a = render_formation(pos4, None, np.array([1.0, 1.0, 9.0, 9.0]), None, slots4, trails=tr)
    b = render_formation(pos4[:, :2], None, np.array([1.0, 1.0]), None, slots4[:, :2], trails=tr[..., :2])
    assert np.array_equal(a, b)
    # auto bounds keep every robot in view
    bnd = R.formation_bounds(pos4, slots4, tr)
    for i in range(5):
        assert _px(a, pos4[i, :2], bnd) == follower_color(i)
    # minimum span of 1 m around a single point
    x0, x1, y0, y1 = R.formation_bounds(np.array([[3.0, 4.0]]))
    assert x1 - x0 >= 1.0 and y1 - y0 >= 1.0 and x0 < 3.0 < x1 and y0 < 4.0 < y1
    assert np.isfinite(R.formation_bounds(np.full((3, 2), np.nan))).all()


def test_invalid_inputs_raise():
    pos = np.zeros((3, 2))
    with pytest.raises(ValueError):
        render_formation(pos, np.zeros(2), None)
    with pytest.raises(ValueError):
        render_formation(pos, None, None, edges=[(0, 3)])
    with pytest.raises(ValueError):
        render_formation(pos, None, None, pinned=[5])
    with pytest.raises(ValueError):
        render_formation(pos, None, None, trails=np.zeros((4, 2, 2)))
    with pytest.raises(ValueError):
        Canvas(10, 10, (1.0, 0.0, 0.0, 1.0))


# --------------------------------------------------------------------------
# Canvas primitives
# --------------------------------------------------------------------------


def test_canvas_mapping_keeps_aspect():
    c = Canvas(100, 200, (0.0, 1.0, 0.0, 1.0))
    assert c.scale == pytest.approx(100.0)
    assert c.bounds == pytest.approx((-0.5, 1.5, 0.0, 1.0))
    assert c.world_to_pixel((0.5, 0.5)) == (50, 100)
    assert c.world_to_pixel((0.0, 1.0)) == (0, 50)  # y up: top row
    assert np.allclose(c.pixel_to_world(0, 50), (0.005, 0.995))


def test_canvas_primitives_basic():
    c = Canvas(100, 100, (0.0, 1.0, 0.0, 1.0))
    c.fill("#102030")
    assert tuple(c.image[3, 7]) == (16, 32, 48)
    c.fill((1.0, 1.0, 1.0))
    assert np.all(c.image == 255)
    c.circle((0.5, 0.5), 0.3, (0, 0, 255), thickness_px=2)
    assert tuple(c.image[50, 80]) == (0, 0, 255)  # on the ring
    assert tuple(c.image[50, 50]) == (255, 255, 255)  # centre untouched
    c.line((0.1, 0.1), (0.9, 0.1), (0, 200, 0), thickness_px=3)
    col = c.image[:, 50]
    assert _mask(col[None], (0, 200, 0)).sum() == 3
    c.cross((0.5, 0.5), 9, (200, 0, 0))
    assert tuple(c.image[50, 50]) == (200, 0, 0)
    c.arrow((0.1, 0.9), (0.9, 0.9), (0, 0, 0))
    assert tuple(c.image[10, 50]) == (0, 0, 0)
    # tiny disk still marks its centre pixel
    c.disk((0.235, 0.635), 1e-6, (9, 9, 9))
    assert tuple(c.image[36, 23]) == (9, 9, 9)


def test_no_heavy_imports_at_import_time():
    path = Path(R.__file__)
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('ftform_render_probe', {str(path)!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        "bad = [k for k in ('matplotlib', 'PIL', 'pygame', 'scipy', 'gymnasium') if k in sys.modules]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr


def test_show_human_without_display_raises(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection via $DISPLAY is Linux-specific")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="human rendering needs a display"):
        R.show_human(np.zeros((8, 8, 3), np.uint8))
    R.close_human()  # no-op without a window


def test_save_png_roundtrip(tmp_path):
    f = render_formation(**_scene())
    p = tmp_path / "frame.png"
    save_png(p, f)
    assert np.array_equal(_read_png(p), f)
    try:
        from PIL import Image
    except ImportError:
        pass
    else:
        assert np.array_equal(np.asarray(Image.open(p).convert("RGB")), f)
    # sample frame for humans to look at
    try:
        save_png(Path("/tmp") / "ftform_render_test_sample.png", render_formation(**_scene(n=6, t_len=200)))
    except OSError:
        pass

