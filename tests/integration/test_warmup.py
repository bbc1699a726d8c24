"""`python -m vehicle_sim.dynamics.warmup`, which `make` runs after installing: it leaves
numba's cache of both kernels on disk, so the first fleet starts without compiling."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from vehicle_sim.dynamics import kernel

pytestmark = pytest.mark.integration


@pytest.mark.skipif(not kernel.AVAILABLE, reason="numba is not in use here")
def test_the_warm_up_leaves_both_kernels_cached() -> None:
    done = subprocess.run([sys.executable, "-m", "vehicle_sim.dynamics.warmup"],
                          capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stderr
    assert "kernels ready in" in done.stdout
    cache = Path(kernel.__file__).parent / "__pycache__"
    for name in ("step_fleet", "close_pairs"):
        assert list(cache.glob(f"kernel.{name}-*.nbi")), f"no numba cache for {name}"
