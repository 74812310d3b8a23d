"""The actions a dict policy takes on a PettingZoo env, shared by the tests."""
import numpy as np


def policy_actions(env, policy, seed: int, steps: int) -> np.ndarray:
    """Reset ``env`` and ``policy`` with ``seed`` and return the actions of ``steps``
    steps, (steps, N, A), agents in ``env.possible_agents`` order."""
    obs, _ = env.reset(seed=seed)
    policy.reset(seed=seed)
    out = []
    for _ in range(steps):
        act = policy(obs)
        out.append(np.stack([act[a] for a in env.possible_agents]))
        obs, *_ = env.step(act)
    return np.asarray(out)
