"""The README's engine snippet runs as written (a user copies it first)."""
import os

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_readme_engine_snippet_runs_and_fuses(monkeypatch):
    with open(os.path.join(ROOT, "README.md")) as f:
        text = f.read()
    start = text.index("```python", text.index("### The engine API")) + len("```python")
    code = text[start:text.index("```", start)]
    monkeypatch.chdir(ROOT)
    env = {}
    exec(compile(code, "README.md (engine API)", "exec"), env)
    assert np.isfinite(env["mean"]).all() and np.all(np.linalg.eigvalsh(env["cov"]) > 0)
    assert env["b"].links["robot1"].fused == 1   # robot2 fused robot1's message
