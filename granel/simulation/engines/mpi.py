"""Running under MPI: the launcher bundled with the ``mpich`` wheel.

``granel run ... --np N`` starts ``mpiexec -n N python -m granel.cli run ...``
(the same command without ``--np``); every rank then runs the same driver
(:mod:`granel.simulation.driver`) and the engine splits the work. A user's own
launcher does the same thing directly: ``mpirun -n 64 granel run ...`` or
``srun granel run ...`` (docs/simulate.md).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from ...errors import EngineUnavailableError

__all__ = ["launcher_rank", "mpiexec_path", "under_launcher"]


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


#: rank variables that MPI launchers set for the processes they start (MPICH/Hydra, Open MPI, PMIx, MVAPICH)
_MPI_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "MV2_COMM_WORLD_RANK")
#: Slurm's task number, also set in a batch script outside srun (so it does not mean "under a launcher")
_SLURM_RANK_VARIABLE = "SLURM_PROCID"


def launcher_rank() -> int:
    """This process's MPI rank as the launcher (mpiexec, mpirun, srun) announced it; 0 outside MPI."""
    for name in (*_MPI_RANK_VARIABLES, _SLURM_RANK_VARIABLE):
        value = os.environ.get(name)
        if value is not None and value.strip().isdigit():
            return int(value)
    return 0


def under_launcher() -> bool:
    """Whether an MPI launcher (mpiexec, mpirun, srun) started this process."""
    return any(os.environ.get(name) is not None for name in _MPI_RANK_VARIABLES)
