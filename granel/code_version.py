"""granel's code version: the release number and a hash of the package's own source.

``__version__`` changes only with a release, so a cache keyed by it would reuse results that an edited
granel computes differently. :func:`code_version` adds the SHA-256 of every ``.py`` file of the
installed package (its path inside the package and its bytes, in sorted order): any change to the code
gives another version, an unchanged checkout or reinstall the same one. The run files carry it.

A stage of the reproduction depends on less than the whole package: :func:`code_sha256` hashes only
the modules a piece of work can run, the static import closure (:func:`import_closure`) of its entry
modules, so that editing a figure never makes a kept simulation or its measurement stale, while
editing the contact law always remakes the simulation.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from pathlib import Path

__all__ = ["code_version", "source_sha256", "import_closure", "code_sha256"]

PACKAGE = Path(__file__).resolve().parent


def source_sha256(root: Path = PACKAGE) -> str:
    """SHA-256 over the package's ``.py`` files under ``root``: each one's relative path and bytes."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


@functools.cache
def code_version() -> str:
    """``"<release>+<first 12 hex digits of source_sha256()>"``, computed once per process."""
    from .version import __version__

    return f"{__version__}+{source_sha256()[:12]}"


def _modules(root: Path) -> dict[str, Path]:
    """Module name (``granel.x.y``; a package by its name) -> file, for every ``.py`` under ``root``."""
    out = {}
    for path in root.rglob("*.py"):
        if "__pycache__" in path.parts:
            continue
        parts = ("granel",) + path.relative_to(root).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imported(path: Path, name: str, modules: dict[str, Path]) -> set[str]:
    """The granel modules that the file ``path`` (module ``name``) imports anywhere in its text."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.Import):
            bases = [a.name for a in node.names]
            found.update(b for b in bases if b.split(".")[0] == "granel")
            continue
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
            base = f"{base}.{node.module}" if node.module else base
        else:
            base = node.module or ""
        if base.split(".")[0] != "granel":
            continue
        found.add(base)
        found.update(f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in modules)
    return {m for m in found if m in modules}


def import_closure(entries, root: Path = PACKAGE) -> list[Path]:
    """The files of the modules ``entries`` (names such as ``granel.simulation``; a package stands for
    every module in it) and of every granel module they import, directly or not, with the ``__init__``
    of each package on the way (but the top package's, which imports the whole public API). Imports are
    read from the source (also those inside functions); a module loaded by name at run time must be
    among the entries."""
    modules = _modules(root)
    todo = [m for e in entries for m in modules if m == e or m.startswith(e + ".")]
    missing = [e for e in entries if not any(m == e or m.startswith(e + ".") for m in modules)]
    if missing:
        raise ValueError(f"no granel module {', '.join(missing)} under {root}")
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parent = name.rpartition(".")[0]
        if parent and parent != "granel":
            todo.append(parent)
        todo.extend(_imported(modules[name], name, modules) - seen)
    return sorted(modules[m] for m in seen if m != "granel")


def code_sha256(entries, root: Path = PACKAGE) -> str:
    """The release and the SHA-256 of :func:`import_closure` (each file's path in the package and bytes):
    what a piece of work that starts at ``entries`` runs."""
    from .version import __version__

    digest = hashlib.sha256(f"{__version__}\0".encode())
    for path in import_closure(tuple(entries), root):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
