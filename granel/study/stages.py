"""Stages of a long computation whose products are kept and reused while their inputs are unchanged.

The reproduction (``granel reproduce``) is a chain of stages: simulate each flow, measure it, track
elements, analyse, draw. Each stage writes its products into a folder of its own under the output
folder and, when it finishes, a manifest (``stage.json``) with the digest of its inputs (a JSON-able
dict: scenario, options, granel's version, the digests of the stages it reads), the products'
sizes and SHA-256, and the time it took. Running the stage again:

* reuses it, without calling it, when the manifest's digest is the inputs' and every product is there
  with its recorded size and SHA-256;
* calls it with ``resume=True`` when a run with the same inputs started and did not finish (its
  ``stage.started`` marker is there): a stage that checkpoints (a simulation) continues;
* otherwise clears the folder and calls it afresh.

Manifests are written atomically (a temporary file, then a rename), so a kill at any moment leaves
either the old manifest or the new one.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import InputError, MissingInputError, RunFileError
from ..files.publish import write_atomically

__all__ = ["StageResult", "StageStore", "inputs_digest"]

MANIFEST = "stage.json"
STARTED = "stage.started"


def inputs_digest(inputs: dict) -> str:
    """SHA-256 of a stage's inputs, with granel's version (a new granel recomputes every stage)."""
    from .. import __version__

    try:
        text = json.dumps({"inputs": inputs, "granel_version": __version__}, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"stage inputs must be JSON-able ({exc})") from None
    return hashlib.sha256(text.encode()).hexdigest()


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclass(frozen=True)
class StageResult:
    """What a stage produced: its folder, its products (names in the folder), the inputs' digest,
    whether it was reused, and the seconds it took when it ran (0 when reused, the recorded time in
    ``recorded_seconds``)."""

    name: str
    folder: Path
    products: tuple[str, ...]
    digest: str
    reused: bool
    seconds: float
    recorded_seconds: float

    def path(self, product: str) -> Path:
        if product not in self.products:
            raise InputError(f"stage {self.name} has no product {product!r}; it made {', '.join(self.products)}")
        return self.folder / product


class StageStore:
    """The stages of one output folder (``root``), each in ``root/<name>/``."""

    def __init__(self, root):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def _manifest(self, folder: Path) -> dict | None:
        try:
            return json.loads((folder / MANIFEST).read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            raise RunFileError(f"{folder / MANIFEST}: the stage's manifest cannot be read ({exc}); delete the "
                               "folder to run the stage again") from None

    def _intact(self, folder: Path, manifest: dict) -> bool:
        for name, record in manifest.get("products", {}).items():
            path = folder / name
            if not path.is_file() or path.stat().st_size != record["size"] or _file_sha256(path) != record["sha256"]:
                return False
        return True

    def load(self, name: str) -> StageResult:
        """The finished stage ``name`` as it is stored (no digest check); an error naming what to run when
        it is missing or its products are not intact."""
        folder = self.root / name
        manifest = self._manifest(folder) if folder.is_dir() else None
        if manifest is None:
            raise MissingInputError(f"{folder}: the stage {name} has not finished; run the computation that makes it "
                                    "first")
        if not self._intact(folder, manifest):
            raise RunFileError(f"{folder}: a product of the stage {name} is missing or changed since it was made; "
                               "run the computation again to remake it")
        return StageResult(name, folder, tuple(manifest["products"]), manifest["digest"], True, 0.0,
                           float(manifest.get("seconds", 0.0)))

    def run(self, name: str, inputs: dict, compute: Callable[..., list[str]], resume: bool = True,
            force: bool = False) -> StageResult:
        """Run (or reuse) the stage ``name``: ``compute(folder, resume=bool)`` writes its products into
        ``folder`` and returns their names. ``resume=False``: a stage that started with the same inputs
        and did not finish is started afresh instead of continued. ``force=True``: run it even where
        it could be reused (e.g. to redraw figures after granel's figure code changed)."""
        if not name or "/" in name or name.startswith("."):
            raise InputError(f"stage name {name!r}: expected a plain folder name")
        folder = self.root / name
        digest = inputs_digest(inputs)
        manifest = self._manifest(folder) if folder.is_dir() else None
        if not force and manifest is not None and manifest.get("digest") == digest and self._intact(folder, manifest):
            return StageResult(name, folder, tuple(manifest["products"]), digest, True, 0.0,
                               float(manifest.get("seconds", 0.0)))
        started = folder / STARTED
        resume = resume and started.is_file() and started.read_text().strip() == digest and manifest is None
        if not resume and folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / MANIFEST).unlink(missing_ok=True)
        started.write_text(digest + "\n")
        t0 = time.perf_counter()
        products = list(compute(folder, resume=resume))
        seconds = time.perf_counter() - t0
        records = {}
        for product in products:
            path = folder / product
            if not path.is_file():
                raise InputError(f"stage {name} says it made {product!r}, but {path} is not a file")
            records[product] = {"size": path.stat().st_size, "sha256": _file_sha256(path)}
        record = {"stage": name, "digest": digest, "inputs": inputs, "products": records, "seconds": seconds,
                  "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        write_atomically(folder / MANIFEST, lambda tmp: tmp.write_text(json.dumps(record, indent=1, sort_keys=True)))
        started.unlink(missing_ok=True)
        return StageResult(name, folder, tuple(records), digest, False, seconds, seconds)
