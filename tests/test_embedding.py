"""docs/embedding.md's example: a user's own program stepping the generated agent against its own
devices (no simulator). The page shows the file unchanged, and the file runs and reaches its goal."""
from __future__ import annotations

import os
import subprocess
import sys

from conftest import ROOT

EXAMPLE = ROOT / "examples" / "embedding" / "step_agent.py"


def test_the_page_shows_the_example_unchanged():
    page = (ROOT / "docs" / "embedding.md").read_text(encoding="utf-8")
    assert "```python\n" + EXAMPLE.read_text(encoding="utf-8") + "```" in page


def test_the_example_runs_and_reaches_the_last_waypoint():
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, str(EXAMPLE)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "3000 motor commands, waypoint 2, final distance to the last waypoint 0.000 mm" in proc.stdout


def test_the_example_needs_no_simulated_world():
    code = (f"import runpy, sys; ns = runpy.run_path({str(EXAMPLE)!r}); assert ns['main']() == 0; "
            "assert 'easpec.runtime.world.scene' not in sys.modules, 'a simulated world was loaded'; "
            "assert 'easpec.harness' not in sys.modules, 'the harness was loaded'")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_importing_a_generated_controller_imports_no_simulator():
    """A controller for a real robot imports what its operations use (NumPy, Pinocchio, OpenCV
    for its vision) and not MuJoCo or its GL bindings: MuJoCo is imported only where a kinematic
    model is built from an MJCF."""
    import subprocess
    import sys

    code = ("import sys, easpec.generated.a_1; "
            "print(sorted(m for m in ('mujoco', 'glfw', 'OpenGL', 'matplotlib', 'zenoh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
