"""The package's shape: the study (granel.study) sits on the library, never the other way round."""

from __future__ import annotations

import ast
from pathlib import Path

import granel

PACKAGE = Path(granel.__file__).parent


def _module_name(path: Path, package: Path) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module that ``source`` (the text of ``module``) imports, relative imports resolved."""
    here = module.split(".") if is_package else module.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            if node.module is None or target == "granel":  # `from .. import study`, `from granel import study`
                found.update(f"{target}.{alias.name}" for alias in node.names)
    return found


def study_imports_outside_the_study(package: Path = PACKAGE) -> list[str]:
    """``file: module`` for every import of granel.study by a module outside it."""
    bad = []
    for path in sorted(package.rglob("*.py")):
        name = _module_name(path, package)
        if name == "granel.study" or name.startswith("granel.study."):
            continue
        for target in sorted(imported_modules(path.read_text(), name, path.name == "__init__.py")):
            if target == "granel.study" or target.startswith("granel.study."):
                bad.append(f"{path.relative_to(package.parent)}: {target}")
    return bad


def test_nothing_outside_the_study_imports_it():
    assert study_imports_outside_the_study() == []


def test_the_check_finds_an_import_of_the_study(tmp_path):
    """The check above can fail: a library module that imports the study, absolutely or relatively."""
    pkg = tmp_path / "granel"
    (pkg / "study").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "study" / "__init__.py").write_text("from ..frame import Frame\n")  # the study may use the library
    (pkg / "frame.py").write_text("x = 1\n")
    (pkg / "absolute.py").write_text("def f():\n    from granel.study.report import numbers_table\n")
    (pkg / "sub").mkdir()
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "relative.py").write_text("from ..study import reproduce\nfrom .. import study\n")
    assert study_imports_outside_the_study(pkg) == [
        "granel/absolute.py: granel.study.report",
        "granel/sub/relative.py: granel.study",
    ]
