"""Running under MPI: the launcher bundled with the ``mpich`` wheel.

``granel run ... --np N`` starts ``mpiexec -n N python -m granel.cli run ...``
(the same command without ``--np``); every rank then runs the same driver
(:mod:`granel.simulation.driver`) and the engine splits the work. A user's own
launcher does the same thing directly: ``mpirun -n 64 granel run ...`` or
``srun granel run ...`` (docs/simulate.md).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from ...errors import EngineUnavailableError

__all__ = ["mpiexec_path"]


def mpiexec_path() -> str:
    """The mpiexec of this environment (the mpich wheel installs it beside python), else the first on PATH."""
    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    found = shutil.which("mpiexec")
    if found is None:
        raise EngineUnavailableError(
            "no mpiexec found; install the LAMMPS extra (pip install -e .[lammps]), which brings mpich"
        )
    return found
