"""Measuring in several worker processes gives, in order, bitwise what one process gives."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import xarray as xr

import granel
from granel.cli import main
from granel.measurement import measure_run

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


def test_measurement_of_two_sizes_in_workers_equals_one_process_bitwise():
    """Measurement.run/stream: cells and boxes from one pass per frame, in two processes, windows too."""
    with granel.load(EXAMPLE) as run:
        both = granel.Measurement(granel.CellGrid.for_box(run[0].box), blocks=(None, (2, 1, 2)))
        frames = range(0, len(run), 3)
        serial, parallel = both.run(run, frames=frames), both.run(run, frames=frames, workers=2)
        assert len(serial) == 2 and serial[0].sizes["time"] == len(frames)
        for a, b in zip(serial, parallel):
            for k in range(a.sizes["time"]):
                _same(a.isel(time=k), b.isel(time=k))
        windows = list(both.stream(run, window=2, workers=2))
        cells_only = list(measure_run(run, window=2))
        boxes_only = list(measure_run(run, window=2, block=(2, 1, 2)))
        assert len(windows) == len(cells_only) == len(boxes_only) > 1
        for (c, b), c1, b1 in zip(windows, cells_only, boxes_only):
            _same(c, c1)
            _same(b, b1)


def test_cli_workers(tmp_path, capsys):
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "one.nc"), "--quiet"]) == 0
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "two.nc"), "--workers", "2", "--quiet"]) == 0
    with xr.open_dataset(tmp_path / "one.nc") as a, xr.open_dataset(tmp_path / "two.nc") as b:
        for name in a.data_vars:
            assert np.array_equal(a[name].values, b[name].values, equal_nan=a[name].dtype.kind == "f"), name
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "x.nc"), "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err


def test_dask_cluster_equals_one_process_bitwise(tmp_path, capsys):
    """measure_run(scheduler=...) and granel measure --scheduler on a local distributed cluster of two
    worker processes give, in order, bitwise the serial fields."""
    distributed = __import__("pytest").importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with granel.load(EXAMPLE) as run:
            for kwargs in ({}, {"window": 2}):
                serial = list(measure_run(run, **kwargs))
                with distributed.Client(cluster) as client:
                    on_dask = list(measure_run(run, scheduler=client, **kwargs))
                assert len(serial) == len(on_dask) > 1
                for a, b in zip(serial, on_dask):
                    _same(a, b)
        assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "one.nc"), "--quiet"]) == 0
        assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "dask.nc"), "--scheduler",
                     cluster.scheduler_address, "--quiet"]) == 0
    with xr.open_dataset(tmp_path / "one.nc") as a, xr.open_dataset(tmp_path / "dask.nc") as b:
        for name in a.data_vars:
            assert np.array_equal(a[name].values, b[name].values, equal_nan=a[name].dtype.kind == "f"), name


def test_dask_errors(tmp_path, capsys):
    __import__("pytest").importorskip("distributed")
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "x.nc"), "--scheduler", "tcp://127.0.0.1:1",
                 "--quiet"]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in capsys.readouterr().err
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "y.nc"), "--scheduler", "tcp://127.0.0.1:1",
                 "--workers", "2"]) == 2
    assert "give one of them" in capsys.readouterr().err


def test_dask_scheduler_without_workers_is_an_error(tmp_path, capsys):
    distributed = __import__("pytest").importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "x.nc"), "--scheduler",
                     cluster.scheduler_address, "--quiet"]) == 2
    assert "has no workers" in capsys.readouterr().err


def test_a_worker_refuses_a_file_that_is_not_the_clients_run(tmp_path):
    """Every worker opens the run by its path: one that finds another run there (another run_id, or the
    same run_id with other frames) refuses instead of measuring it under the client's provenance."""
    import shutil

    import pytest

    from granel.errors import RunFileError
    from granel.measurement import Measurement
    from granel.measurement.run import _dask_measure, _worker_open, run_identity

    with granel.load(EXAMPLE) as run:
        expected = run_identity(run)
        measurement = Measurement(granel.CellGrid.for_box(run[0].box))
    path = tmp_path / "run.h5"
    shutil.copy(EXAMPLE, path)
    assert _dask_measure(str(path), [0], measurement, expected)[0].sizes  # the same run: measured
    for wrong, says in (({**expected, "run_id": "0" * 32}, "run_id"), ({**expected, "index": "f" * 64}, "other frames")):
        with pytest.raises(RunFileError, match=f"found another run.*{says}"):
            _worker_open(str(path), wrong)
        path.touch()  # the dask worker reopens a file whose identity changed
        with pytest.raises(RunFileError, match="every worker must see the client's run file"):
            _dask_measure(str(path), [0], measurement, wrong)


def test_dask_over_tls_equals_one_process(tmp_path, capsys):
    """A tls:// scheduler, with the client's credentials given as files (--tls-ca-file, --tls-cert,
    --tls-key); a tls:// address without credentials, or credentials with a tcp:// address, is refused."""
    import pytest

    import shutil
    import subprocess

    distributed = pytest.importorskip("distributed")
    if shutil.which("openssl") is None:
        pytest.skip("openssl makes the test's self-signed certificate")
    pem = {"cert": tmp_path / "cert.pem", "key": tmp_path / "key.pem"}
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
                    "-keyout", str(pem["key"]), "-out", str(pem["cert"])], check=True, capture_output=True)
    pem["ca"] = pem["cert"]  # self-signed: the certificate is its own authority
    cert, key = str(pem["cert"]), str(pem["key"])
    security = distributed.Security(tls_ca_file=cert, tls_client_cert=cert, tls_client_key=key,
                                    tls_scheduler_cert=cert, tls_scheduler_key=key, tls_worker_cert=cert,
                                    tls_worker_key=key, require_encryption=True)
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "one.nc"), "--quiet"]) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tls://",
                                  security=security, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "tls.nc"), "--scheduler", address,
                     "--tls-ca-file", str(pem["ca"]), "--tls-cert", str(pem["cert"]), "--tls-key", str(pem["key"]),
                     "--quiet"]) == 0
        capsys.readouterr()
        assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "x.nc"), "--scheduler", address,
                     "--quiet"]) == 2
        assert "speaks TLS: give the client's credentials (--tls-ca-file" in capsys.readouterr().err
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "y.nc"), "--scheduler", "tcp://127.0.0.1:1",
                 "--tls-ca-file", str(pem["ca"]), "--tls-cert", str(pem["cert"]), "--quiet"]) == 2
    assert "is not tls://" in capsys.readouterr().err
    with xr.open_dataset(tmp_path / "one.nc") as a, xr.open_dataset(tmp_path / "tls.nc") as b:
        for name in a.data_vars:
            assert np.array_equal(a[name].values, b[name].values, equal_nan=a[name].dtype.kind == "f"), name
