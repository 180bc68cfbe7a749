"""The compiled kernels against themselves as plain Python (NUMBA_DISABLE_JIT=1).

The same small SCB run (contact detection, the three contact laws, force scatter, boundary
pass, integrator, bond breaks) runs in two processes. Rounding differs only where the compiled
path fuses multiply-adds, so states agree to ~1e-12 and every break happens at the same step.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).parent
pytestmark = pytest.mark.slow


def _run(out: Path, *, jit: bool) -> dict:
    env = dict(os.environ)
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    subprocess.run([sys.executable, str(HERE / "jit_reference_run.py"), str(out)], env=env,
                   check=True, timeout=600, capture_output=True)
    return dict(np.load(out))


def test_plain_python_path_matches_the_compiled_kernels(tmp_path):
    compiled = _run(tmp_path / "compiled.npz", jit=True)
    python = _run(tmp_path / "python.npz", jit=False)
    assert len(compiled["crack_step"]) >= 5  # the break path is exercised
    np.testing.assert_array_equal(python["crack_step"], compiled["crack_step"])
    scale = np.abs(compiled["load"]).max()
    np.testing.assert_allclose(python["load"], compiled["load"], rtol=0, atol=1e-9 * scale)
    for key in ("pos", "vel", "rot", "omg"):
        np.testing.assert_allclose(python[key], compiled[key], rtol=0,
                                   atol=1e-8 * np.abs(compiled[key]).max(), err_msg=key)
