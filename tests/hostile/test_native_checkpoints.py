"""The native engine's saved state (checkpoints and packings, .npz) is checked before the kernels use it
(issue 22): numba checks no bounds, so a damaged or crafted file must be refused with one EngineError,
never read or written out of bounds, never a traceback or a crash.

The engine's threads must not start in the test process (the hostile suite forks, and GNU OpenMP
refuses a fork after its threads ran), so the state is made, and the engine restored and stepped, in
spawned Python processes; the checks themselves (``read_saved_state``, the first thing ``restore``
does) run here, on every crafted and fuzzed file."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from granel.errors import EngineError, GranelError
from granel.simulation.engines.native.saved import read_saved_state

from .damage import flip_byte, truncate
from .test_fuzz import FUZZ_FILES

FORMAT = "granel-native-2"
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_MAKE = """
import json, sys
from tests.native.test_bitwise import _engine
engine = _engine(1)
engine.advance(200)
print(json.dumps(engine.save(sys.argv[1])))
"""

_STEP = """
import json, sys
from granel.errors import GranelError
from granel.model.contact_law import HookeanHistory
from granel.model.geometry import SlitSilo
from granel.simulation.engines.native import NativeEngine
state = json.loads(sys.argv[1])
for path in sys.argv[2:]:
    engine = NativeEngine(threads=1)
    try:
        engine.restore(path, SlitSilo(width=10.0, depth=8.0, slit_width=6.0), HookeanHistory(), dt=1e-4,
                       state=state)
    except GranelError as exc:
        print(json.dumps({"path": path, "refused": str(exc)}), flush=True)
        continue
    engine.advance(20)
    print(json.dumps({"path": path, "n": int(engine.s.n)}), flush=True)
"""


def _python(script, *args, timeout=240):
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A checkpoint of a small draining silo (lists built, histories carried), and its save() state."""
    path = tmp_path_factory.mktemp("native") / "state.npz"
    made = _python(_MAKE, path)
    assert made.returncode == 0, made.stderr
    return path, json.loads(made.stdout.strip().splitlines()[-1])


def _arrays(path):
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k].copy() for k in data.files}


def _write(path, arrays, compress=False):
    (np.savez_compressed if compress else np.savez)(path, **arrays)
    return path


def _refused(path, says):
    with pytest.raises(EngineError) as caught:
        read_saved_state(path, FORMAT)
    assert says in str(caught.value), str(caught.value)


def _crafted(arrays, case):
    a = {k: v.copy() for k, v in arrays.items()}
    if case == "pair_j out of range":
        a["pair_j"][3] = len(a["list_ids"]) + 1000
    elif case == "negative owner":
        a["owner"][0] = -5
    elif case == "rev_pair out of range":
        a["rev_pair"][-1] = 10**9
    elif case == "offsets not monotone":
        a["pair_start"][5], a["pair_start"][6] = a["pair_start"][6] + 3, a["pair_start"][5]
    elif case == "offsets past the pairs":
        a["rev_start"][-1] += 7
    elif case == "list_row out of range":
        a["list_row"][0] = len(a["list_ids"])
    elif case == "wrong dtype":
        a["pair_j"] = a["pair_j"].astype(np.int64)
    elif case == "short array":
        a["radius"] = a["radius"][:-1]
    elif case == "missing array":
        del a["hist"]
    elif case == "nan position":
        a["x"][2, 1] = np.nan
    elif case == "zero mass":
        a["mass"][4] = 0.0
    elif case == "bad kind":
        a["kind"][0] = 9
    elif case == "duplicate id":
        a["ids"][1] = a["ids"][0]
    elif case == "bad meta":
        import ast

        a["meta"] = np.array(repr({**ast.literal_eval(str(a["meta"])), "step": -3}))
    elif case == "meta not a dict":
        a["meta"] = np.array("__import__('os').system('true')")
    elif case == "object array":
        a["ids"] = np.array([object()] * len(a["ids"]), dtype=object)
    return a


CASES = {
    "pair_j out of range": "pair_j holds rows outside", "negative owner": "owner holds rows outside",
    "rev_pair out of range": "rev_pair holds rows outside", "offsets not monotone": "offsets",
    "offsets past the pairs": "offsets", "list_row out of range": "list_row holds rows outside",
    "wrong dtype": "is int64", "short array": "radius", "missing array": "no array 'hist'",
    "nan position": "not finite", "zero mass": "mass <= 0", "bad kind": "kind", "duplicate id": "same id",
    "bad meta": "step", "meta not a dict": "not a native engine checkpoint", "object array": "holds Python objects",
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_crafted_state_is_refused(saved, tmp_path, case):
    arrays = _arrays(saved[0])
    if case == "object array":  # np.savez pickles object arrays; the reader never unpickles
        path = tmp_path / "bad.npz"
        np.savez(path, **_crafted(arrays, case))
    else:
        path = _write(tmp_path / "bad.npz", _crafted(arrays, case))
    _refused(path, CASES[case])


def test_a_header_claiming_more_than_it_holds_allocates_nothing(saved, tmp_path):
    """A member whose .npy header claims 10^12 rows is refused from its header, before numpy allocates."""
    arrays = _arrays(saved[0])
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        for name, value in arrays.items():
            buffer = io.BytesIO()
            if name == "x":
                np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False,
                                                             "shape": (10**12, 3)})
                buffer.write(value.tobytes())
            else:
                np.lib.format.write_array(buffer, value, allow_pickle=False)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    _refused(path, "claims")


def test_a_compressed_member_is_refused(saved, tmp_path):
    path = _write(tmp_path / "z.npz", _arrays(saved[0]), compress=True)
    _refused(path, "compressed")


def test_a_packing_of_another_engine_is_refused(saved, tmp_path):
    path = tmp_path / "lammps.packing"
    path.write_bytes(b"LAMMPS (restart file)\0" + os.urandom(200))
    _refused(path, "cannot be read")


DAMAGE = [("truncate", k / 20) for k in range(20)] + [("flip", (k + 0.5) / 40) for k in range(40)]


def _damaged(src, dst, kind, where):
    size = os.path.getsize(src)
    if kind == "truncate":
        return truncate(src, dst, int(where * size))
    return flip_byte(src, dst, min(size - 1, int(where * size)))


@FUZZ_FILES
@given(st.sampled_from(["truncate", "flip"]), st.floats(0.0, 1.0))
def test_fuzz_checkpoint_damage(saved, tmp_path_factory, kind, where):
    """A cut or a flipped byte anywhere: accepted, or refused with granel's error, never another."""
    dst = _damaged(saved[0], tmp_path_factory.mktemp("damaged") / "state.npz", kind, where)
    try:
        read_saved_state(dst, FORMAT)
    except GranelError:
        pass


def test_the_engine_restores_and_steps_every_accepted_damage_and_refuses_the_rest(saved, tmp_path):
    """In one spawned process: the good state, crafted ones, scrambled ones (every index in range, the
    lists inconsistent) and 60 damaged copies, each restored and stepped 20 steps or refused with
    granel's error; the process never crashes (numba would not say so: a segfault, or silent writes
    elsewhere)."""
    paths = [saved[0]]
    arrays = _arrays(saved[0])
    for case in ("pair_j out of range", "offsets past the pairs", "list_row out of range"):
        paths.append(_write(tmp_path / f"{case.replace(' ', '-')}.npz", _crafted(arrays, case)))
    rng = np.random.default_rng(3)
    for k in range(3):  # in range but inconsistent (lists of other pairs, scrambled): must step, not crash
        a = {name: v.copy() for name, v in arrays.items()}
        m, p = len(a["list_ids"]), len(a["pair_j"])
        a["pair_j"] = rng.integers(0, m, p).astype(np.int32)
        a["owner"] = rng.integers(0, m, p).astype(np.int32)
        a["rev_pair"] = rng.permutation(p).astype(np.int64)
        a["list_row"] = rng.integers(-1, m, len(a["ids"])).astype(np.int64)
        paths.append(_write(tmp_path / f"scrambled-{k}.npz", a))
    for k, (kind, where) in enumerate(DAMAGE):
        paths.append(_damaged(saved[0], tmp_path / f"damaged-{k}.npz", kind, where))
    done = _python(_STEP, json.dumps(saved[1]), *paths)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    results = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert len(results) == len(paths)
    assert results[0].get("n", 0) > 0, results[0]
    assert all("refused" in r for r in results[1:4]), results[1:4]
    assert all("n" in r for r in results[4:7]), results[4:7]
    # the zip's CRC-32 catches every cut and flipped byte, so none of the damaged copies is stepped
    assert all("refused" in r for r in results[7:]), [r for r in results[7:] if "refused" not in r]
