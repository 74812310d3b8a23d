"""The formation tasks behind TorchRL, team-steps/s: the batched env
(``agents.torchrl_batched.FormationBatchedEnv``, K teams on one batch core) against
TorchRL's ``SerialEnv`` of K one-team views (``agents.benchmarl_task.FormationTorchRLEnv``,
what BenchMARL builds for a one-team env), interleaved.

    python benchmarks/bench_torchrl_env.py [--repeats 5] [--teams 8 64] [--steps 200]
        [--tasks wmr_realistic_residual wmr_realistic] [--json OUT]

Needs the marl extra (``pip install torch==2.13.0 && pip install -e ".[marl]"``).  Each
measured run resets the env and rolls ``--steps`` random residuals out
(``env.rollout(..., break_when_any_done=False)``, TorchRL's own loop: a random action
from the spec, ``step_and_maybe_reset``), each task with ``max_cycles`` 500.  One torch thread, one thread for the compiled step.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _interleave import Case, Ratio, base_parser, run, single_thread, positive_int  # noqa: E402

single_thread()

import time  # noqa: E402

MARL_HINT = "pip install torch==2.13.0 && pip install -e \".[marl]\""


TASKS = ("wmr_realistic_residual", "wmr_realistic", "hmas_realistic_residual", "hmas_realistic")


def _task(name: str, batched: bool):
    try:
        import torch
        from agents.benchmarl_task import FormationTask
    except ImportError as exc:
        sys.exit(f"this benchmark needs the marl extra: {MARL_HINT} ({exc})")
    torch.set_num_threads(1)
    return FormationTask[name.upper()].get_task({"max_cycles": 500, "batched": batched})


def case(task_name: str, batched: bool, teams: int, steps: int) -> Case:
    name = f"{task_name}: {'FormationBatchedEnv' if batched else 'SerialEnv of one-team views'}, K={teams}"

    def setup():
        task = _task(task_name, batched)
        make = task.get_env_fun(num_envs=teams, continuous_actions=True, seed=0, device="cpu")
        if batched:
            env = make()
        else:
            from torchrl.envs import SerialEnv

            env = SerialEnv(teams, make)
        seed = [0]

        def measure() -> float:
            env.set_seed(seed[0])
            seed[0] += teams
            t0 = time.perf_counter()
            env.rollout(steps, break_when_any_done=False)
            return teams * steps / (time.perf_counter() - t0)

        return measure

    return Case(name, setup, "team-steps/s")


def main(argv=None):
    p = base_parser(__doc__, repeats=5)
    p.add_argument("--teams", type=positive_int, nargs="+", default=[8, 64], help="K, the teams per env")
    p.add_argument("--steps", type=positive_int, default=200, help="steps per measured rollout")
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS[:2]), help="the tasks to measure")
    args = p.parse_args(argv)
    teams = [2] if args.smoke else args.teams
    steps = 5 if args.smoke else args.steps
    repeats = 1 if args.smoke else args.repeats
    cases, ratios = [], []
    for task in args.tasks:
        for K in teams:
            b, s = case(task, True, K, steps), case(task, False, K, steps)
            cases += [b, s]
            ratios.append(Ratio(f"{task}: batched / serial, K={K}", b.name, s.name))
    res = run(cases, repeats, title=f"Formation tasks behind TorchRL, {steps} steps per rollout, {repeats} interleaved runs",
              ratios=ratios)
    return res.report(args.json)


if __name__ == "__main__":
    main()
