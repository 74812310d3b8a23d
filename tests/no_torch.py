"""pytest plugin (``-p tests.no_torch``): torch and the RL libraries cannot be imported.

``.ci/run`` runs the env and baseline tests with it, so they are shown to need neither
torch nor SB3: a test that needs them must ``pytest.importorskip`` them and is skipped.
"""
import importlib.abc
import sys

BLOCKED = ("torch", "stable_baselines3", "sb3_contrib", "ray", "benchmarl", "torchrl", "tensordict")


class _Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} is blocked in this run (tests/no_torch.py)")
        return None


def pytest_configure(config):
    loaded = [m for m in sys.modules if m.split(".")[0] in BLOCKED]
    if loaded:
        raise RuntimeError(f"already imported before the block: {sorted(loaded)[:5]}")
    sys.meta_path.insert(0, _Blocker())
