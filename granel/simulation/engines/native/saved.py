"""Reading the native engine's saved state (checkpoints and packings, ``.npz``), checked before use.

The kernels index arrays with the saved ones (neighbour-list offsets, partner rows, owners) and numba
checks no bounds, so a damaged or crafted file could read and write outside the arrays. Every array is
checked here before the engine sees it: present, of its dtype and shape, its offsets monotone and its
indices in range, the physics finite. The file is read only as far as its headers allow: numpy's own
``.npz`` writer stores members uncompressed, and a member whose header claims more bytes than it holds
is refused before anything is allocated. Each failure is one :class:`~granel.errors.EngineError`
naming the file and what is wrong.
"""

from __future__ import annotations

import ast
import zipfile
from pathlib import Path

import numpy as np

from ....errors import EngineError

__all__ = ["read_saved_state"]

_F3 = ("x", "v", "omega", "f", "torque", "vhold")
#: each array: its dtype and its shape in the symbols n (particles), m (list rows), p (pairs), w (walls)
SCHEMA = {
    "ids": ("int64", ("n",)), "radius": ("float64", ("n",)), "mass": ("float64", ("n",)), "kind": ("int8", ("n",)),
    **{name: ("float64", ("n", 3)) for name in _F3},
    "whist": ("float64", ("n", "w", 3)), "wforce": ("float64", ("n", "w", 3)), "wtouch": ("bool", ("n", "w")),
    "list_row": ("int64", ("n",)),
    "pair_start": ("int64", ("m+1",)), "pair_j": ("int32", ("p",)), "hist": ("float64", ("p", 3)),
    "pforce": ("float64", ("p", 3)), "ptorque": ("float64", ("p", 3)), "ptouch": ("bool", ("p",)),
    "rev_start": ("int64", ("m+1",)), "rev_pair": ("int64", ("p",)), "owner": ("int32", ("p",)),
    "list_ids": ("int64", ("m",)), "x_built": ("float64", ("n", 3)),
}
_META = {"format": str, "step": int, "max_id": int, "stale": bool, "lists_stale": bool, "mu_particles": float,
         "mu_walls": float, "width": float, "depth": float, "slit_width": float}


def read_saved_state(path, expected_format: str) -> tuple[dict, dict[str, np.ndarray]]:
    """``(meta, arrays)`` of the saved state at ``path``, every array checked (module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise EngineError(f"{path}: no such native engine checkpoint")
    try:
        with zipfile.ZipFile(path) as archive:
            members = {info.filename: info for info in archive.infolist()}
            if "meta.npy" not in members:
                raise EngineError(f"{path}: not a native engine checkpoint (no meta record); was it written by "
                                  "another engine? A run continues only with the engine that started it")
            meta = _read_meta(archive, members["meta.npy"], path, expected_format)
            arrays = {}
            for name in SCHEMA:
                info = members.get(f"{name}.npy")
                if info is None:
                    raise EngineError(f"{path}: the saved state has no array {name!r}: damaged, or written by "
                                      "another granel; start the run again from its packing")
                arrays[name] = _read_member(archive, info, path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, ValueError) as exc:
        raise EngineError(f"{path}: the native engine's saved state cannot be read ({type(exc).__name__}: {exc}); "
                          "the file is damaged: start again from the packing or an earlier checkpoint") from None
    _check_arrays(arrays, path)
    return meta, arrays


def _read_meta(archive, info, path, expected_format) -> dict:
    if info.file_size > 1 << 16:
        raise EngineError(f"{path}: the saved state's meta record is {info.file_size} bytes, not a few hundred")
    with archive.open(info) as fh:
        value = np.lib.format.read_array(fh, allow_pickle=False)
    try:
        meta = ast.literal_eval(str(value))
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != expected_format:
        found = meta.get("format") if isinstance(meta, dict) else "none"
        raise EngineError(f"{path}: not a native engine checkpoint of this granel (format {found!r}, expected "
                          f"{expected_format!r}); a run continues only with the engine and granel that started it")
    for key, kind in _META.items():
        value = meta.get(key)
        ok = isinstance(value, bool) if kind is bool else (
            isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value) if kind is float
            else isinstance(value, kind) and not isinstance(value, bool))
        if not ok:
            raise EngineError(f"{path}: the saved state's {key} is {value!r}, not of type {kind.__name__}: damaged")
    if meta["step"] < 0 or meta["max_id"] < 0 or meta["width"] <= 0 or meta["depth"] <= 0 or meta["slit_width"] < 0:
        raise EngineError(f"{path}: the saved state's step, ids or container are out of range ({meta}): damaged")
    return meta


def _read_member(archive, info, path) -> np.ndarray:
    """One ``.npy`` member, refused when its header claims more bytes than the member holds."""
    name = info.filename[:-4]
    if info.compress_type != zipfile.ZIP_STORED:
        raise EngineError(f"{path}: array {name!r} is compressed; granel stores its state uncompressed, so the "
                          "file was written by something else")
    with archive.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}.get(version)
        if reader is None:
            raise EngineError(f"{path}: array {name!r} has .npy format {version}, not one numpy writes")
        shape, fortran, dtype = reader(fh)
        if dtype.hasobject:
            raise EngineError(f"{path}: array {name!r} holds Python objects; refused")
        claimed = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
        if claimed > info.file_size:
            raise EngineError(f"{path}: array {name!r} claims {claimed} bytes ({shape}) but holds {info.file_size}: "
                              "damaged")
    with archive.open(info) as fh:
        return np.lib.format.read_array(fh, allow_pickle=False)


def _check_arrays(arrays: dict[str, np.ndarray], path) -> None:
    n, m, p = len(arrays["ids"]), len(arrays["list_ids"]), len(arrays["pair_j"])
    w = arrays["whist"].shape[1] if arrays["whist"].ndim == 3 else -1
    if w not in (2, 4):
        raise EngineError(f"{path}: the saved state has wall histories of shape {arrays['whist'].shape}: damaged")
    sizes = {"n": n, "m": m, "m+1": m + 1, "p": p, "w": w}
    for name, (dtype, shape) in SCHEMA.items():
        a = arrays[name]
        want = tuple(sizes.get(s, s) for s in shape)
        if name == "x_built" and n and a.shape == (0, 3):
            continue
        if a.dtype != np.dtype(dtype) or a.shape != want:
            raise EngineError(f"{path}: array {name!r} is {a.dtype} {a.shape}, expected {dtype} {want}: damaged")
    for name in ("x", "v", "omega", "f", "torque", "vhold", "radius", "mass", "whist", "hist"):
        if not np.isfinite(arrays[name]).all():
            raise EngineError(f"{path}: array {name!r} holds values that are not finite: damaged")
    if n and (arrays["radius"].min() <= 0 or arrays["mass"].min() <= 0):
        raise EngineError(f"{path}: a particle has a radius or mass <= 0: damaged")
    if n and not set(np.unique(arrays["kind"]).tolist()) <= {0, 1, 2}:
        raise EngineError(f"{path}: a particle's kind is not mobile, frozen or moving (0, 1, 2): damaged")
    if n and len(np.unique(arrays["ids"])) != n:
        raise EngineError(f"{path}: two particles have the same id: damaged")
    for start, count, what in (("pair_start", p, "pairs"), ("rev_start", p, "reverse pairs")):
        offsets = arrays[start]
        if offsets[0] != 0 or offsets[-1] != count or (np.diff(offsets) < 0).any():
            raise EngineError(f"{path}: the neighbour list's {what} offsets ({start}) are not 0 to {count} in order: "
                              "damaged")
    for name, hi in (("pair_j", m), ("owner", m), ("rev_pair", p)):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() >= hi):
            raise EngineError(f"{path}: {name} holds rows outside 0 to {hi - 1}: damaged")
    rows = arrays["list_row"]
    if rows.size and (rows.min() < -1 or rows.max() >= m):
        raise EngineError(f"{path}: list_row holds rows outside -1 to {m - 1}: damaged")
