"""Fields files and tracers as VTK XML files for ParaView (written with pyevtk).

``granel export vtk FIELDS.nc --out DIR [--tracers TRACERS.nc]`` writes

* ``DIR/fields_NNNN.vtr``: one rectilinear grid per record, the cells being
  granel's elements, every field as cell data under its own name, scalars as
  1 component, vectors 3, tensors 9 (row-major: xx xy xz yx ... zz); the
  units and descriptions are in ``DIR/fields_units.json`` and in a comment
  of the ``.pvd``;
* ``DIR/fields.pvd``: the collection, with each record's time (tau);
* ``DIR/export.json``: what the export was made from (the fields file, the
  run it was measured from: run_id, frames, digests; the tracers file).
* ``DIR/tracers_NNNN.vtp`` and ``DIR/tracers.pvd`` (with ``--tracers``): the
  tracers' paths up to each snapshot as polylines in the x-z plane at the
  cell's y centre, their fields as point data.

Elements that overlap (blocks with a stride below their size) are not a grid
of cells: they are refused with that reason.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...errors import InputError, OutputExistsError

__all__ = ["cell_edges", "fields_to_vtk"]


def cell_edges(ds) -> list[np.ndarray]:
    """The faces of a fields file's elements along x, y, z (from their centres and ``element_size``);
    elements that overlap or leave gaps (blocks measured with a stride) are refused."""
    size = np.asarray(ds.attrs.get("element_size", [2.5, 8.0, 2.5]), dtype=np.float64).reshape(3)
    edges = []
    for name, s in zip("xyz", size):
        centres = np.asarray(ds[name].values, dtype=np.float64)
        if len(centres) > 1 and not np.allclose(np.diff(centres), s, rtol=1e-9, atol=1e-9):
            raise InputError(f"the elements overlap or leave gaps along {name} (centres {np.diff(centres)[0]:g} d "
                             f"apart, elements {s:g} d): only adjacent cells can be exported; measure without "
                             "--block-stride to export")
        edges.append(np.concatenate([centres - 0.5 * s, [centres[-1] + 0.5 * s]]))
    return edges


def _cell_arrays(ds, k: int) -> dict:
    """Every field of record ``k`` as (name -> (values in VTK cell order, components))."""
    out = {}
    for name, var in ds.data_vars.items():
        dims = var.dims
        if dims[:4] != ("time", "x", "y", "z"):
            continue
        values = np.asarray(var.isel(time=k).values, dtype=np.float64)
        extra = values.shape[3:]
        # VTK numbers cells x fastest: transpose (x, y, z, ...) to (z, y, x, ...), flatten in C order
        values = np.moveaxis(values, (0, 1, 2), (2, 1, 0))
        comps = int(np.prod(extra)) if extra else 1
        out[name] = (np.ascontiguousarray(values.reshape(-1, comps)).reshape(-1), comps)
    return out


def _write_grid(path: Path, edges, arrays: dict) -> Path:
    from pyevtk.vtk import VtkFile, VtkRectilinearGrid  # noqa: PLC0415 - an optional extra

    x, y, z = edges
    end = (len(x) - 1, len(y) - 1, len(z) - 1)
    w = VtkFile(str(path.with_suffix("")), VtkRectilinearGrid)
    w.openGrid(start=(0, 0, 0), end=end)
    w.openPiece(start=(0, 0, 0), end=end)
    w.openElement("Coordinates")
    for name, c in zip(("x_coordinates", "y_coordinates", "z_coordinates"), edges):
        w.addHeader(name, c.dtype.name, c.size, 1)
    w.closeElement("Coordinates")
    w.openData("Cell")
    n_cells = end[0] * end[1] * end[2]
    for name, (values, comps) in arrays.items():
        w.addHeader(xml_name(name), values.dtype.name, n_cells, comps)
    w.closeData("Cell")
    w.closePiece()
    w.closeGrid()
    for c in edges:
        w.appendData(c)
    for values, _ in arrays.values():
        w.appendData(values)
    w.save()
    return Path(w.getFileName())


def _check_same_run(fields, tracers, name) -> None:
    """Refuse tracers that were not followed through these fields: another run (``run_id``), or times the
    fields do not hold (tracers read the fields of every snapshot they visit)."""
    a, b = str(fields.attrs.get("run_id", "") or ""), str(tracers.attrs.get("run_id", "") or "")
    if a and b and a != b:
        raise InputError(f"--tracers {name} were followed through run {b}, but the fields are of run {a}; give the "
                         "tracers made from these fields (granel tracers RUN --fields FIELDS)")
    for key in ("run_index_sha256", "run_particles_sha256"):  # runs without a run_id: their index and particles
        a, b = str(fields.attrs.get(key, "") or ""), str(tracers.attrs.get(f"fields_{key}", "") or "")
        if a and b and a != b:
            raise InputError(f"--tracers {name} were followed through fields of another run (or of other frames): "
                             f"their {key} differs from the fields'; give the tracers made from these fields")
    if "time" not in tracers.coords or "time" not in fields.coords:
        raise InputError(f"--tracers {name}: not a tracers file of granel (no time coordinate)")
    times = np.asarray(fields.time.values, dtype=np.float64)
    missing = [float(t) for t in np.asarray(tracers.time.values, dtype=np.float64)
               if not np.isclose(times, t, rtol=0, atol=1e-9 * max(1.0, abs(t))).any()]
    if missing:
        raise InputError(f"--tracers {name} hold {len(missing)} times the fields do not (the first t = {missing[0]:g} "
                         "tau): they were followed through other fields; give the tracers made from these")


def _provenance(ds, fields, tracers) -> dict:
    """What the export was made from (DIR/export.json): the fields file and the run it was measured from
    (run_id, frames in record order, index and particle digests), the tracers file, granel's version."""
    from ...code_version import code_version  # noqa: PLC0415

    keys = ("run_file", "run_id", "run_frames", "run_index_sha256", "run_particles_sha256")
    run = {k: (np.asarray(ds.attrs[k]).tolist() if k == "run_frames" else str(ds.attrs[k])) for k in keys
           if k in ds.attrs}
    return {"fields_file": None if not isinstance(fields, (str, os.PathLike)) else os.path.abspath(fields),
            "run": run, "tracers_file": None if not isinstance(tracers, (str, os.PathLike)) else os.path.abspath(tracers),
            "granel_version": code_version()}


def xml_comment(text: str) -> str:
    """``text`` safe inside ``<!-- -->``: no ``--`` (which ends no comment but makes the XML invalid), no
    trailing ``-``, no characters XML forbids."""
    text = "".join(ch for ch in text if ch in "\t\n\r" or ord(ch) >= 0x20)
    while "--" in text:
        text = text.replace("--", "- -")
    return text.rstrip("-")


def xml_name(name: str) -> str:
    """A data array's name as an XML attribute value (quotes, ``<`` and ``&`` escaped)."""
    from xml.sax.saxutils import escape  # noqa: PLC0415

    return escape("".join(ch for ch in str(name) if ord(ch) >= 0x20), {'"': "&quot;"})


def _write_pvd(path: Path, entries: list[tuple[float, Path]], note: str = "") -> Path:
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">']
    if note:
        lines.append(f"<!-- {xml_comment(note)} -->")
    lines.append("  <Collection>")
    for time, file in entries:
        lines.append(f'    <DataSet timestep="{time!r}" group="" part="0" file="{file.name}"/>')
    lines += ["  </Collection>", "</VTKFile>"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_polylines(path: Path, lines: list[np.ndarray], point_data: dict) -> Path:
    """``lines``: (n_k, 3) points of each polyline; ``point_data``: name -> values for all points in order."""
    from pyevtk.vtk import VtkFile, VtkPolyData  # noqa: PLC0415

    points = np.concatenate(lines) if lines else np.zeros((0, 3))
    n = len(points)
    connectivity = np.arange(n, dtype=np.int64)
    offsets = np.cumsum([len(line) for line in lines]).astype(np.int64)
    coords = tuple(np.ascontiguousarray(points[:, a]) for a in range(3))
    w = VtkFile(str(path.with_suffix("")), VtkPolyData)
    w.openGrid()
    w.openPiece(npoints=n, nlines=len(lines))
    w.openElement("Points")
    w.addHeader("points", "float64", n, 3)
    w.closeElement("Points")
    w.openElement("Lines")
    w.addHeader("connectivity", "int64", n, 1)
    w.addHeader("offsets", "int64", len(lines), 1)
    w.closeElement("Lines")
    w.openData("Point")
    for name, values in point_data.items():
        w.addHeader(xml_name(name), "float64", n, 1)
    w.closeData("Point")
    w.closePiece()
    w.closeGrid()
    w.appendData(coords)
    w.appendData(connectivity)
    w.appendData(offsets)
    for values in point_data.values():
        w.appendData(np.ascontiguousarray(values, dtype=np.float64))
    w.save()
    return Path(w.getFileName())


def _write_tracers(folder: Path, tracers, y: float) -> list[tuple[float, Path]]:
    """Each snapshot: every tracer's path so far (its finite positions) as a polyline, fields as point data."""
    times = np.asarray(tracers.time.values, dtype=np.float64)
    scalars = [n for n, v in tracers.data_vars.items() if v.dims == ("tracer", "time") and n not in ("x", "z")]
    entries = []
    for k, t in enumerate(times):
        lines, data = [], {n: [] for n in scalars}
        for tr in range(tracers.sizes["tracer"]):
            px = np.asarray(tracers.x.values[tr, : k + 1], dtype=np.float64)
            pz = np.asarray(tracers.z.values[tr, : k + 1], dtype=np.float64)
            keep = np.isfinite(px) & np.isfinite(pz)
            if not keep.any():
                continue
            lines.append(np.stack([px[keep], np.full(int(keep.sum()), y), pz[keep]], axis=1))
            for n in scalars:
                data[n].append(np.asarray(tracers[n].values[tr, : k + 1], dtype=np.float64)[keep])
        joined = {n: np.concatenate(v) if v else np.zeros(0) for n, v in data.items()}
        entries.append((float(t), _write_polylines(folder / f"tracers_{k:04d}.vtp", lines, joined)))
    return entries


#: the files an export writes into its folder (an earlier export's are what --overwrite removes first)
EXPORT_PATTERNS = ("fields_*.vtr", "fields.pvd", "fields_units.json", "tracers_*.vtp", "tracers.pvd", "export.json")


def _earlier_export(out: Path) -> list[Path]:
    return sorted(p for pattern in EXPORT_PATTERNS for p in out.glob(pattern)) if out.is_dir() else []


def fields_to_vtk(fields, out, tracers=None, overwrite: bool = False) -> list[Path]:
    """Write a fields file (path or Dataset) and optionally a tracers file as VTK files in folder ``out``;
    returns the files written (the ``.pvd`` collections last). A folder that holds an earlier export is
    refused unless ``overwrite``; then that export's files (:data:`EXPORT_PATTERNS`, nothing else) are
    removed first, so no stale snapshot of a longer export stays beside the new ones."""
    import xarray as xr  # noqa: PLC0415

    try:
        import pyevtk  # noqa: F401, PLC0415
    except ImportError:
        raise InputError("export to VTK needs pyevtk (a dependency of granel): pip install pyevtk") from None
    from ..fields import load_fields  # noqa: PLC0415

    ds = load_fields(fields) if not isinstance(fields, xr.Dataset) else fields
    name = tracers
    if tracers is not None:  # read, and refused, before anything is written
        from ..fields import read_netcdf  # noqa: PLC0415

        tracers = (tracers if isinstance(tracers, xr.Dataset) else
                                  read_netcdf(tracers, "tracers file", "run granel tracers again"))
        _check_same_run(ds, tracers, name)
    out = Path(out)
    earlier = _earlier_export(out)
    if earlier and not overwrite:
        raise OutputExistsError(f"--out {out} holds an earlier export ({len(earlier)} files, e.g. {earlier[0].name}); "
                                "give --overwrite to replace it (its .vtr, .vtp, .pvd files go first, nothing else), "
                                "or another --out")
    for path in earlier:
        path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    edges = cell_edges(ds)
    written, entries = [], []
    for k, t in enumerate(np.asarray(ds.time.values, dtype=np.float64)):
        path = _write_grid(out / f"fields_{k:04d}.vtr", edges, _cell_arrays(ds, k))
        written.append(path)
        entries.append((float(t), path))
    units = "; ".join(f"{n} [{v.attrs.get('units', '')}]" for n, v in ds.data_vars.items()
                      if v.dims[:4] == ("time", "x", "y", "z"))
    collections = [_write_pvd(out / "fields.pvd", entries, f"granel fields, time in tau; {units}")]
    import json  # noqa: PLC0415

    (out / "fields_units.json").write_text(json.dumps(
        {n: {"units": v.attrs.get("units", ""), "description": v.attrs.get("long_name", "")}
         for n, v in ds.data_vars.items() if v.dims[:4] == ("time", "x", "y", "z")}, indent=1))
    (out / "export.json").write_text(json.dumps(_provenance(ds, fields, name), indent=1))
    if tracers is not None:
        tracer_entries = _write_tracers(out, tracers, float(ds.y.values[0]) if ds.sizes.get("y", 0) else 0.0)
        written += [p for _, p in tracer_entries]
        collections.append(_write_pvd(out / "tracers.pvd", tracer_entries, "granel tracers, time in tau"))
    return written + collections
