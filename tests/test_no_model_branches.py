"""agents/ and baselines/ ask a robot model what it offers (ftform_env.robot_model.Capabilities,
the classes' declared ``family``) instead of branching on its name."""
import ast
from pathlib import Path

from ftform_env.model_registry import model_names

ROOT = Path(__file__).resolve().parents[1]


def _branches(path: Path, root: Path = ROOT):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and any(isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn)) for op in node.ops):
            for side in [node.left, *node.comparators]:
                names = [side] if isinstance(side, ast.Constant) else list(getattr(side, "elts", []))
                if any(isinstance(c, ast.Constant) and c.value in model_names() for c in names):
                    yield f"{path.relative_to(root)}:{node.lineno}"


def test_no_branch_on_a_model_name_in_agents_or_baselines():
    found = [hit for pkg in ("agents", "baselines") for f in sorted((ROOT / pkg).rglob("*.py")) for hit in _branches(f)]
    assert not found, found


def test_the_check_sees_a_branch(tmp_path):
    f = tmp_path / "probe.py"
    f.write_text('def f(family):\n    return 1 if family == "wmr" else 2\n\n\ndef g(m):\n    return m in ("hmas", "x")\n')
    assert sorted(_branches(f, tmp_path)) == ["probe.py:2", "probe.py:6"]
