"""VTK export read back by VTK's own XML readers: every array equals the fields (and tracers) file."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pytest

from granel.cli import main
from granel.files.fields import load_fields

vtk = pytest.importorskip("vtk", reason="VTK's readers are the test's client (pip install vtk)")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402

EXAMPLE = files("granel") / "data/example-push.h5"


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    assert main(["measure", str(EXAMPLE), "--out", str(folder / "f.nc"), "--frames", "0:4", "--quiet"]) == 0
    assert main(["tracers", str(EXAMPLE), "--fields", str(folder / "f.nc"), "--out", str(folder / "t.nc"), "--quiet"]) == 0
    assert main(["export", "vtk", str(folder / "f.nc"), "--tracers", str(folder / "t.nc"), "--out",
                 str(folder / "vtk")]) == 0
    return folder


def _read(reader_class, path):
    reader = reader_class()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def test_every_field_reads_back(measured):
    ds = load_fields(measured / "f.nc")
    for k in range(ds.sizes["time"]):
        grid = _read(vtk.vtkXMLRectilinearGridReader, measured / "vtk" / f"fields_{k:04d}.vtr")
        assert grid.GetDimensions() == tuple(ds.sizes[a] + 1 for a in "xyz")
        edges = vtk_to_numpy(grid.GetXCoordinates())
        assert np.allclose(0.5 * (edges[1:] + edges[:-1]), ds.x.values)
        cells = grid.GetCellData()
        names = {cells.GetArrayName(i) for i in range(cells.GetNumberOfArrays())}
        fields = [n for n, v in ds.data_vars.items() if v.dims[:4] == ("time", "x", "y", "z")]
        assert names == set(fields)
        for name in fields:
            want = ds[name].isel(time=k).values.astype(np.float64)
            array = cells.GetArray(name)
            comps = int(np.prod(want.shape[3:])) if want.ndim > 3 else 1
            assert array.GetNumberOfComponents() == comps, name
            got = vtk_to_numpy(array).reshape(tuple(reversed(want.shape[:3])) + want.shape[3:])
            got = np.moveaxis(got, (0, 1, 2), (2, 1, 0))
            assert np.array_equal(got, want, equal_nan=True), name
    pvd = (measured / "vtk" / "fields.pvd").read_text()
    assert pvd.count("<DataSet") == ds.sizes["time"] and 'timestep="' in pvd and "p [m g / d^2]" in pvd


def test_tracers_read_back_as_polylines(measured):
    import xarray as xr

    with xr.open_dataset(measured / "t.nc") as tr:
        last = tr.sizes["time"] - 1
        poly = _read(vtk.vtkXMLPolyDataReader, measured / "vtk" / f"tracers_{last:04d}.vtp")
        alive = np.isfinite(tr.x.values) & np.isfinite(tr.z.values)
        assert poly.GetNumberOfLines() == int(alive.any(axis=1).sum()) > 0
        assert poly.GetNumberOfPoints() == int(alive.sum())
        points = vtk_to_numpy(poly.GetPoints().GetData())
        assert np.array_equal(points[:, 0], tr.x.values[alive]) and np.array_equal(points[:, 2], tr.z.values[alive])
        got = vtk_to_numpy(poly.GetPointData().GetArray("mu"))
        assert np.array_equal(got, tr.mu.values[alive], equal_nan=True)


def test_overlapping_blocks_are_refused(tmp_path, capsys):
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "b.nc"), "--frames", "0:1", "--block", "2", "1", "2",
                 "--block-stride", "1", "1", "1", "--quiet"]) == 0
    assert main(["export", "vtk", str(tmp_path / "b.nc"), "--out", str(tmp_path / "v")]) == 2
    assert "overlap" in capsys.readouterr().err


def test_an_earlier_export_is_replaced_only_with_overwrite_and_leaves_no_stale_snapshot(measured, tmp_path):
    """issue 22: export vtk wrote into an existing folder and left the stale .vtr of a longer export."""
    out = tmp_path / "vtk"
    assert main(["export", "vtk", str(measured / "f.nc"), "--out", str(out)]) == 0  # 4 snapshots
    (out / "notes.txt").write_text("mine")
    short = tmp_path / "short.nc"
    assert main(["measure", str(EXAMPLE), "--out", str(short), "--frames", "0:2", "--quiet"]) == 0
    assert main(["export", "vtk", str(short), "--out", str(out)]) == 2, "an earlier export is refused"
    assert len(list(out.glob("fields_*.vtr"))) == 4
    assert main(["export", "vtk", str(short), "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.glob("fields_*.vtr")) == ["fields_0000.vtr", "fields_0001.vtr"]
    assert (out / "notes.txt").read_text() == "mine", "nothing but the export's own files is removed"


def test_the_export_says_what_it_was_made_from(measured):
    import json

    import xarray as xr

    record = json.loads((measured / "vtk" / "export.json").read_text())
    with xr.open_dataset(measured / "f.nc") as ds:
        assert record["run"]["run_index_sha256"] == ds.attrs["run_index_sha256"]
        assert record["run"]["run_frames"] == np.atleast_1d(ds.attrs["run_frames"]).tolist()
    assert record["fields_file"].endswith("f.nc") and record["tracers_file"].endswith("t.nc")
    assert "+" in record["granel_version"]


def test_tracers_of_other_fields_are_refused_before_anything_is_written(measured, tmp_path, capsys):
    """Tracers followed through another run, or through fields of other frames, are refused (exit 2) and
    nothing is written."""
    import xarray as xr

    with xr.open_dataset(measured / "t.nc") as tr:
        other = tr.load().copy()
    assert other.attrs["fields_run_index_sha256"] and other.attrs["fields_run_particles_sha256"]
    # the bundled run has no run_id: its index and particles digests tell the runs apart
    for key, says in (("fields_run_particles_sha256", "of another run"), ("fields_run_index_sha256", "of another run")):
        hostile = other.copy()
        hostile.attrs[key] = "0" * 32
        hostile.to_netcdf(tmp_path / f"{key}.nc")
        assert main(["export", "vtk", str(measured / "f.nc"), "--tracers", str(tmp_path / f"{key}.nc"), "--out",
                     str(tmp_path / "a")]) == 2
        assert says in capsys.readouterr().err and not (tmp_path / "a").exists()
    assert main(["measure", str(EXAMPLE), "--out", str(tmp_path / "late.nc"), "--frames", "2:6", "--quiet"]) == 0
    assert main(["export", "vtk", str(tmp_path / "late.nc"), "--tracers", str(measured / "t.nc"), "--out",
                 str(tmp_path / "b")]) == 2
    assert "or of other frames" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_hostile_units_and_names_still_make_valid_xml(measured, tmp_path):
    """Units and names are the fields file's, so anything: the .pvd comment and the arrays' names stay
    valid XML (parsed by ElementTree and by VTK's reader)."""
    import xml.etree.ElementTree as ET

    from granel.files.exporters.vtk import fields_to_vtk

    ds = load_fields(measured / "f.nc")
    ds["phi"].attrs["units"] = 'd -- "<x>" & --> '
    ds = ds.rename({"p": 'p<"&>--'})
    fields_to_vtk(ds, tmp_path / "vtk")
    ET.parse(tmp_path / "vtk" / "fields.pvd")
    grid = _read(vtk.vtkXMLRectilinearGridReader, tmp_path / "vtk" / "fields_0000.vtr")
    assert grid.GetCellData().GetArray('p<"&>--') is not None
