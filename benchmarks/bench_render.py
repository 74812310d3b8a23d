"""Milliseconds per rgb_array frame: 30 robots, 500-point trails, ring edges; and one
frame of the default WMR env (3 robots, 250-step trails).

    python benchmarks/bench_render.py [--repeats 15]
"""
import argparse
import statistics
import time

import numpy as np

from baselines.cliargs import positive_int
from ftform_env import wmr_formation_v0
from ftform_env.render import render_formation


def _times(fn, repeats):
    fn()  # warm-up (imports Pillow)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=positive_int, default=15)
    args = p.parse_args(argv)
    n, t_len = 30, 500
    t = np.linspace(0, 2 * np.pi, t_len)
    lead = np.stack([1.5 * np.cos(t), 1.5 * np.sin(t)], axis=1)
    ang = np.arange(n) * 2 * np.pi / n
    off = 0.6 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    trails = lead[:, None, :] + off[None] * (1 + 0.3 * np.sin(5 * t))[:, None, None]
    kw = dict(positions=trails[-1], headings=ang, leader=lead[-1], leader_heading=0.3, slots=lead[-1] + off,
              edges=[(j, (j + 1) % n) for j in range(n)], pinned=[0, 15], trails=trails, leader_trail=lead)
    env = wmr_formation_v0.parallel_env(render_mode="rgb_array", max_cycles=1000)
    env.reset(seed=0)
    for _ in range(250):
        env.step({a: np.array([0.3, 0.1]) for a in env.agents})
    for name, fn in (("render_formation 30 robots", lambda: render_formation(**kw)),
                     ("wmr_formation_v0 env.render() 3 robots", env.render)):
        times = _times(fn, args.repeats)
        print(f"{name}: median {statistics.median(times):.2f} ms, min {min(times):.2f}, max {max(times):.2f}")


if __name__ == "__main__":
    main()
