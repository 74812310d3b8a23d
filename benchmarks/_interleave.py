"""Interleaved benchmark runner shared by the speed benchmark scripts.

``run(cases, repeats)`` calls the cases A B C A B C … ``repeats`` times (after one
untimed warm-up round), so machine noise (the other core's load, frequency changes)
hits every contender alike; each call returns one measured number (a rate or a time).
``Results`` gives medians, min, max and ratios of medians, prints a markdown table and
writes JSON.

Peers are optional: a case whose ``setup`` raises ``PeerMissing`` is reported as
skipped (one line saying how to install it) and every ratio that needs it is skipped.
"""
from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

__all__ = ["Case", "Ratio", "Results", "PeerMissing", "run", "peer_import", "timed_rate", "core_step_rate", "machine_info", "base_parser"]

INSTALL_HINT = "pip install '.[bench]'"


class PeerMissing(RuntimeError):
    """A peer package is not installed; its rows are skipped."""


def peer_import(module: str, package: Optional[str] = None):
    """Import a peer lazily; raise ``PeerMissing`` with the install hint if absent."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise PeerMissing(f"peer {package or module} not installed: {INSTALL_HINT} ({exc})") from None


@dataclass
class Case:
    """``setup()`` (untimed, once) returns the measuring callable; each call of it
    returns one number in ``unit`` (``higher_is_better`` for rates, not for times)."""

    name: str
    setup: Callable[[], Callable[[], float]]
    unit: str
    higher_is_better: bool = True
    note: str = ""


@dataclass
class Ratio:
    """``median(numerator) / median(denominator)`` (or ``median(numerator)`` itself when
    ``denominator`` is None: an absolute target); ``target`` and ``op`` (">=" or "<=")
    say what the target asks of it."""

    label: str
    numerator: str
    denominator: Optional[str] = None
    target: Optional[float] = None
    op: str = ">="


@dataclass
class Results:
    cases: List[Case]
    samples: Dict[str, List[float]] = field(default_factory=dict)
    skipped: Dict[str, str] = field(default_factory=dict)
    ratios: List[Ratio] = field(default_factory=list)
    extra: Dict[str, object] = field(default_factory=dict)
    title: str = ""

    def median(self, name: str) -> float:
        return statistics.median(self.samples[name])

    def ratio(self, r: Ratio) -> Optional[float]:
        if r.numerator not in self.samples:
            return None
        if r.denominator is None:
            return self.median(r.numerator)
        if r.denominator not in self.samples:
            return None
        return self.median(r.numerator) / self.median(r.denominator)

    def rows(self) -> List[dict]:
        out = []
        for c in self.cases:
            if c.name in self.samples:
                v = self.samples[c.name]
                out.append(dict(name=c.name, unit=c.unit, median=statistics.median(v), min=min(v), max=max(v), n=len(v), note=c.note))
            else:
                out.append(dict(name=c.name, unit=c.unit, skipped=self.skipped.get(c.name, "not run"), note=c.note))
        return out

    def ratio_rows(self) -> List[dict]:
        out = []
        for r in self.ratios:
            v = self.ratio(r)
            met = None
            if v is not None and r.target is not None:
                met = v >= r.target if r.op == ">=" else v <= r.target
            out.append(dict(label=r.label, value=v, target=None if r.target is None else f"{r.op} {r.target:g}", met=met))
        return out

    def markdown(self) -> str:
        lines = []
        if self.title:
            lines += [f"### {self.title}", ""]
        lines += ["| case | unit | median | min | max | runs |", "|---|---|---|---|---|---|"]
        for row in self.rows():
            if "skipped" in row:
                lines.append(f"| {row['name']} | {row['unit']} | skipped: {row['skipped']} | | | |")
            else:
                lines.append(f"| {row['name']} | {row['unit']} | {_fmt(row['median'])} | {_fmt(row['min'])} | {_fmt(row['max'])} | {row['n']} |")
        rr = self.ratio_rows()
        if rr:
            lines += ["", "| ratio / target | value | target | met |", "|---|---|---|---|"]
            for row in rr:
                value = "skipped (peer missing)" if row["value"] is None else f"{row['value']:.3g}"
                met = "" if row["met"] is None else ("yes" if row["met"] else "**no**")
                lines.append(f"| {row['label']} | {value} | {row['target'] or ''} | {met} |")
        for k, v in self.extra.items():
            lines += ["", *_extra_lines(k, v)]
        return "\n".join(lines)

    def to_json(self) -> dict:
        return dict(title=self.title, machine=machine_info(), rows=self.rows(), ratios=self.ratio_rows(),
                    samples=self.samples, extra=self.extra)

    def report(self, json_path: Optional[str] = None) -> "Results":
        for name, why in self.skipped.items():
            print(why if why.startswith("peer ") else f"{name}: skipped ({why})")
        print(self.markdown())
        if json_path:
            with open(json_path, "w") as f:
                json.dump(self.to_json(), f, indent=2, default=str)
            print(f"wrote {json_path}")
        return self


def _extra_lines(key, value) -> List[str]:
    """A dict of dicts becomes a table (one column per outer key), a dict a two-column
    table, anything else one line."""
    if isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values()):
        cols = list(value)
        names = list(dict.fromkeys(n for v in value.values() for n in v))
        out = [f"{key}:", "", "| | " + " | ".join(str(c) for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
        out += [f"| {n} | " + " | ".join(str(value[c].get(n, "")) for c in cols) + " |" for n in names]
        return out
    if isinstance(value, dict):
        return [f"{key}:", "", "| | |", "|---|---|"] + [f"| {n} | {v} |" for n, v in value.items()]
    return [f"{key}: {value}"]


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    if abs(x) >= 1000:
        return f"{x:,.0f}".replace(",", " ")
    return f"{x:.4g}"


def run(cases: Sequence[Case], repeats: int, warmup: int = 1, title: str = "", ratios: Sequence[Ratio] = ()) -> Results:
    """Set every case up, then call them interleaved: ``warmup`` untimed rounds and
    ``repeats`` measured rounds of A B C …"""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    res = Results(cases=list(cases), ratios=list(ratios), title=title)
    fns = {}
    for c in cases:
        try:
            fns[c.name] = c.setup()
        except PeerMissing as exc:
            res.skipped[c.name] = str(exc)
    for _ in range(warmup):
        for name, fn in fns.items():
            fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            v = float(fn())
            res.samples.setdefault(name, []).append(v)
    return res


def timed_rate(fn: Callable[[], None], count: float) -> float:
    """``count`` / seconds taken by ``fn()``."""
    t0 = time.perf_counter()
    fn()
    return count / (time.perf_counter() - t0)


def step_rate(step: Callable[[], None], steps: int, agent_steps_per_step: float) -> float:
    """Agent-steps per second of ``steps`` calls of ``step``."""
    def loop():
        for _ in range(steps):
            step()

    return timed_rate(loop, steps * agent_steps_per_step)


def core_step_rate(core, steps: int) -> Callable[[], float]:
    """A ``measure()`` for a batch core: teams reset once to seeds 0 … B−1, then
    agent-steps per second of ``steps`` zero-action steps (the untimed warm-up round of
    :func:`run` compiles)."""
    from ftform_env.simulation import spawn_streams

    import numpy as np

    B = core.batch
    core.reset(None, [spawn_streams(s) for s in range(B)])
    a = np.zeros((B, core.n, core.action_dim))
    return lambda: step_rate(lambda: core.step(a), steps, B * core.n)


def core_step_timer(core, steps: int) -> Callable[[], float]:
    """A ``measure()`` for a batch core: reset every team to fresh seeds, then return
    µs per agent-step over ``steps`` zero-action steps."""
    from ftform_env.simulation import spawn_streams

    import numpy as np

    B = core.batch
    a = np.zeros((B, core.n, core.action_dim))
    seed = [0]

    def measure() -> float:
        core.reset(None, [spawn_streams(seed[0] * B + k) for k in range(B)])
        seed[0] += 1
        t0 = time.perf_counter()
        for _ in range(steps):
            core.step(a)
        return 1e6 * (time.perf_counter() - t0) / (steps * B * core.n)

    return measure


def vmas_simple_spread(num_envs: int, n_agents: int = 3):
    """The VMAS peer: ``simple_spread`` on the CPU with one torch thread, reset, and a
    list of zero actions; returns ``(env, actions)``."""
    torch = peer_import("torch")
    torch.set_num_threads(1)
    vmas = peer_import("vmas")
    env = vmas.make_env("simple_spread", num_envs=num_envs, device="cpu", n_agents=n_agents, continuous_actions=True, seed=0)
    env.reset()
    return env, [torch.zeros(num_envs, env.get_agent_action_size(ag)) for ag in env.agents]


def machine_info() -> dict:
    import numpy

    info = dict(python=platform.python_version(), numpy=numpy.__version__, cpus=os.cpu_count(),
                platform=platform.platform(), processor=platform.processor() or platform.machine())
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def positive_int(text: str) -> int:
    """``baselines.cliargs.positive_int``, imported when a flag is parsed: importing
    ``baselines`` loads NumPy, which must wait for :func:`single_thread`."""
    from baselines.cliargs import positive_int as parse

    return parse(text)


def base_parser(doc: str, repeats: int):
    import argparse

    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=positive_int, default=repeats, help="measured rounds (interleaved)")
    p.add_argument("--smoke", action="store_true", help="tiny sizes, a couple of seconds (CI)")
    p.add_argument("--json", metavar="OUT", default=None, help="also write the results as JSON")
    return p


def single_thread() -> None:
    """One BLAS/OpenMP thread (set before NumPy/torch load their pools where possible)
    and one thread for our compiled step (``FTFORM_NUM_THREADS``, unless already set;
    an explicit ``num_threads`` env option still wins)."""
    for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "FTFORM_NUM_THREADS"):
        os.environ.setdefault(k, "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
