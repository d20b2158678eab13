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


#: docstring sections of other conventions than numpydoc's, which granel uses (docs/extending.md)
FOREIGN_SECTIONS = ("Args:", "Arguments:", "Returns:", "Raises:", "Yields:", "Attributes:", "Example:", "Examples:")


def docstring_problems(package: Path = PACKAGE) -> list[str]:
    """``file: what`` for each module without a docstring, public class without one, docstring line over
    110 characters, and docstring in another convention than numpydoc (Google sections, ``:param``)."""
    bad = []
    for path in sorted(package.rglob("*.py")):
        tree = ast.parse(path.read_text())
        where = path.relative_to(package.parent)
        if ast.get_docstring(tree) is None:
            bad.append(f"{where}: no module docstring")
        nodes = [tree] + [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        for node in nodes:
            text = ast.get_docstring(node, clean=False)
            name = getattr(node, "name", "module")
            if text is not None and node is not tree:
                indent = node.body[0].col_offset
                if any(line.strip() and len(line) - len(line.lstrip()) < indent for line in text.splitlines()[1:]):
                    bad.append(f"{where}: {name}: a docstring line indented less than the docstring")
            if text is None:
                if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                    bad.append(f"{where}: class {node.name} has no docstring")
                continue
            for line in text.splitlines():
                if len(line) > 110:
                    bad.append(f"{where}: {name}: a docstring line of {len(line)} characters")
                if line.strip() in FOREIGN_SECTIONS or line.strip().startswith((":param ", ":returns:", ":rtype:")):
                    bad.append(f"{where}: {name}: {line.strip()!r} (numpydoc sections: Parameters, Returns, ...)")
    return bad


def test_docstrings_follow_one_style():
    assert docstring_problems() == []


def test_the_docstring_check_finds_each_problem(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("x = 1\n")
    (package / "b.py").write_text('"""Doc."""\n\nclass Public:\n    pass\n')
    (package / "c.py").write_text('"""Doc."""\n\ndef f(x):\n    """Sum.\n\n    Args:\n        x: a value\n    """\n')
    (package / "d.py").write_text('"""' + "y" * 120 + '"""\n')
    (package / "e.py").write_text('"""Doc.\n\nParameters\n----------\nx : float\n    A value.\n"""\n')
    (package / "f.py").write_text('"""Doc."""\n\ndef f():\n    """Sum.\n\nmoved out of its indent.\n    """\n')
    found = docstring_problems(package)
    assert [f.split(":")[0] for f in found] == ["pkg/a.py", "pkg/b.py", "pkg/c.py", "pkg/d.py", "pkg/f.py"], found
