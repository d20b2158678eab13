"""granel's code version: the release number and a hash of the package's own source.

``__version__`` changes only with a release, so a cache keyed by it would reuse results that an edited
granel computes differently. :func:`code_version` adds the SHA-256 of every ``.py`` file of the
installed package (its path inside the package and its bytes, in sorted order): any change to the code
gives another version, an unchanged checkout or reinstall the same one. The reproduction's stage
digests and the run files carry it.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__all__ = ["code_version", "source_sha256"]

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
    from . import __version__

    return f"{__version__}+{source_sha256()[:12]}"
