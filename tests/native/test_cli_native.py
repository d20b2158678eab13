"""granel run's engine options: the native engine refuses MPI, --device is the native engine's, no GPU is said."""

from __future__ import annotations

import pytest

from granel.cli import main


@pytest.mark.parametrize("argv, message", [
    (["--engine", "native", "--np", "2"], "engine native runs in one process"),
    (["--engine", "lammps", "--device", "cuda"], "engine lammps runs on cpu, not 'cuda'; use --engine native"),
    (["--engine", "native", "--threads", "0"], "threads must be a whole number >= 1"),
])
def test_refusals(tmp_path, capsys, argv, message):
    assert main(["run", "tall-silo", "--size", "demo", "--out", str(tmp_path / "r.h5"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_cuda_without_a_gpu_says_so(tmp_path, capsys):
    cuda = pytest.importorskip("numba.cuda")
    if cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert main(["run", "tall-silo", "--size", "demo", "--engine", "native", "--device", "cuda",
                 "--out", str(tmp_path / "r.h5"), "--quiet"]) == 2
    assert "no usable CUDA GPU" in capsys.readouterr().err
    assert not (tmp_path / "r.h5").exists()
