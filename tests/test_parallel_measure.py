"""Measuring in several worker processes gives, in order, bitwise what one process gives."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import xarray as xr

import granel
from granel.cli import main
from granel.pipeline import measure_run

EXAMPLE = files("granel") / "data/example-push.h5"


def _same(a: xr.Dataset, b: xr.Dataset):
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        x, y = a[name].values, b[name].values
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    assert a.attrs.get("time") == b.attrs.get("time")


def test_two_workers_equal_one_process_bitwise():
    with granel.load(EXAMPLE) as run:
        for kwargs in ({}, {"window": 2}, {"block": (2, 1, 2)}):
            serial = list(measure_run(run, **kwargs))
            parallel = list(measure_run(run, workers=2, **kwargs))
            assert len(serial) == len(parallel) > 1
            for a, b in zip(serial, parallel):
                _same(a, b)


def test_cli_workers(tmp_path, capsys):
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "one.nc"), "--quiet"]) == 0
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "two.nc"), "--workers", "2", "--quiet"]) == 0
    with xr.open_dataset(tmp_path / "one.nc") as a, xr.open_dataset(tmp_path / "two.nc") as b:
        for name in a.data_vars:
            assert np.array_equal(a[name].values, b[name].values, equal_nan=a[name].dtype.kind == "f"), name
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "x.nc"), "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err
