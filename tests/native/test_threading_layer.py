"""The native engine asks numba for its OpenMP threading layer before TBB: where libtbb is installed
(Debian's liggghts brings it) numba would otherwise take TBB, whose wake-up cost (107 us per parallel
loop against OpenMP's 4 us on this project's machine) made a small drain on 2 threads twice as slow."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = """
import numpy as np, numba
import granel.simulation.engines.native.cpu as cpu
numba.set_num_threads(1)  # starts the threading layer, as the engine does before its parallel loops
print(numba.threading_layer())
"""


def test_openmp_is_preferred_where_it_is_available():
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        pytest.skip("numba's OpenMP threading layer is not available here")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "omp"


def test_a_layer_the_user_chose_is_kept():
    env = {**os.environ, "NUMBA_THREADING_LAYER": "workqueue"}
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "workqueue"
