"""Engines declare what they can do (EngineSpec); the command line and the study read the declarations."""

from __future__ import annotations

import pytest

from granel.errors import InputError
from granel.simulation import engines
from granel.simulation.engines import ENGINES, EngineSpec, engine_spec


def test_the_registered_engines_declare_themselves():
    lammps, native = engine_spec("lammps"), engine_spec("native")
    assert lammps.mpi and not native.mpi
    assert lammps.devices == ("cpu",) and native.devices == ("cpu", "cuda")
    assert lammps.options() == {"threads": 1} and lammps.options(threads=4) == {"threads": 4}
    assert native.options(device="cuda") == {"threads": None, "device": "cuda"}
    assert lammps.run_arguments(2) == ["--engine", "lammps", "--np", "2"]
    assert native.run_arguments(3, "cuda") == ["--engine", "native", "--threads", "3", "--device", "cuda"]


def test_a_device_an_engine_lacks_is_refused_with_the_fix():
    with pytest.raises(InputError, match="engine lammps runs on cpu, not 'cuda'; use --engine native"):
        engine_spec("lammps").options(device="cuda")
    with pytest.raises(InputError, match="unknown engine 'nope'; engines are lammps, native"):
        engine_spec("nope")


def test_a_new_engine_is_its_registration(monkeypatch, tmp_path, capsys):
    """One more entry in ENGINES and the command line offers it, with its own threads and devices, and
    refuses MPI ranks for an engine that does not run under MPI; the study passes its options on."""
    from granel.cli import build_parser, main
    from granel.study.reproduce import Options

    made = []
    spec = EngineSpec("toy", lambda **options: made.append(options), "a toy engine",
                      devices=("cpu", "abacus"), threads_help="beads per row")
    monkeypatch.setitem(ENGINES, "toy", spec)
    text = build_parser().format_help() + build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "toy: beads per row" in text and "abacus" in text
    assert main(["run", "tall-silo", "--engine", "toy", "--np", "2", "--out", str(tmp_path / "r.h5")]) == 2
    assert "engine toy runs in one process (beads per row with --threads, or --device abacus)" in capsys.readouterr().err
    assert Options(engine="toy", np=2, device="abacus").engine_args() == ["--engine", "toy", "--threads", "2",
                                                                          "--device", "abacus"]
    assert engines.make_engine("toy", threads=1) is None and made == [{"threads": 1}]
