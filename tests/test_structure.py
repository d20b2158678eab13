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


# ------------------------------------------------------------------ import cycles


def _modules(package: Path) -> dict[str, Path]:
    """module name -> file, for every module of ``package`` (a package's module is its ``__init__.py``)."""
    return {_module_name(path, package): path for path in sorted(package.rglob("*.py"))}


def _prefixes(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts) + 1)]


def imports_run(source: str, module: str, is_package: bool, modules) -> set[str]:
    """The modules of ``modules`` whose code runs, or must have run, for the imports of ``source`` (the text
    of ``module``; every import in it, those inside functions too, as a lazy import only hides a cycle).

    Importing ``a.b.c`` runs ``a``, ``a.b`` and ``a.b.c``, so each of those is an edge -- but for the
    packages that contain ``module`` (its ancestors, and itself where it is a package's ``__init__``):
    Python has begun their ``__init__`` before any code of ``module`` runs, and importing a submodule
    through one of them (``from . import cpu``, ``from granel.files import runfile``) imports that
    submodule, whether or not the package's ``__init__`` has finished. So a package whose ``__init__``
    imports a submodule that imports a sibling through the package (``native/__init__`` -> ``engine``
    -> ``from . import cpu``) is no cycle. What is one: taking a *name* that a containing package's
    ``__init__`` defines (``from . import CellGrid`` in ``measurement/run.py``, ``from . import
    __version__``), which needs that ``__init__`` to have run that far -- the edge goes to the package,
    and where its ``__init__`` imports ``module`` (directly or not) the two are a cycle.
    """
    here = module.split(".") if is_package else module.split(".")[:-1]
    begun = set(_prefixes(".".join(here))) if here else set()
    found = set()

    def runs(target: str) -> None:
        found.update(p for p in _prefixes(target) if p in modules and p not in begun)

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                runs(alias.name)
                if alias.name in begun:  # `import granel` inside granel: its namespace, so its __init__
                    found.add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(here[: len(here) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            runs(base)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules:
                    runs(sub)
                elif base in modules:  # a name the package (or module) defines: its code must have run
                    found.add(base)
    found.discard(module)
    return found


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """module -> the package's modules that its imports run (:func:`imports_run`)."""
    modules = _modules(package)
    return {name: imports_run(path.read_text(), name, path.name == "__init__.py", modules)
            for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one node, each sorted, in order of
    their first node (Tarjan's algorithm, without recursion)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return sorted(found)


def module_cycles(package: Path = PACKAGE) -> list[list[str]]:
    """Groups of modules that import each other, directly or not."""
    return cycles(import_graph(package))


def subpackage_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """``granel.X`` -> the ``granel.Y`` its modules import, for granel's subpackages and top-level modules
    (``granel.files``, ``granel.measurement``, ..., ``granel.cli``); the top package's ``__init__``, which
    gathers the public API from all of them, is left out."""
    top = package.name
    graph: dict[str, set[str]] = {}
    for module, targets in import_graph(package).items():
        if module == top:
            continue
        unit = ".".join(module.split(".")[:2])
        graph.setdefault(unit, set()).update(".".join(t.split(".")[:2]) for t in targets if t != top)
    return {unit: targets - {unit} for unit, targets in graph.items()}


def subpackage_cycles(package: Path = PACKAGE) -> list[list[str]]:
    """Groups of granel's subpackages that import each other, directly or not (the layers: docs/extending.md)."""
    return cycles(subpackage_graph(package))


def test_no_import_cycles():
    assert module_cycles() == []


def test_no_cycles_between_subpackages():
    assert subpackage_cycles() == []


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "pkg"


def test_the_cycle_check_finds_a_cycle(tmp_path):
    """Two modules that import each other (one of them lazily), and a submodule taking a name its package's
    ``__init__`` defines after importing it, are cycles; a package whose ``__init__`` imports a submodule
    that imports a sibling through the package (``from . import b``) is not."""
    pkg = _write(tmp_path, {
        "pkg/__init__.py": "from .ok import x\n",
        "pkg/ok/__init__.py": "from .engine import x\n",
        "pkg/ok/engine.py": "from . import kernels\nfrom pkg.ok import kernels as k\nx = 1\n",
        "pkg/ok/kernels.py": "import numpy\nfrom .. import ok\n",
        "pkg/ring/__init__.py": "",
        "pkg/ring/text.py": "from .binary import read\n",
        "pkg/ring/binary.py": "def read():\n    from .text import DumpError\n",
        "pkg/named/__init__.py": "from .fields import measure\nDEFAULT = 1\n",
        "pkg/named/fields.py": "def measure():\n    from .run import loop\n",
        "pkg/named/run.py": "from . import DEFAULT\n",
    })
    assert module_cycles(pkg) == [["pkg.named", "pkg.named.fields", "pkg.named.run"],
                                  ["pkg.ring.binary", "pkg.ring.text"]]


def test_the_subpackage_check_finds_a_cycle(tmp_path):
    """No module cycle, but pkg.files uses pkg.measurement and pkg.measurement pkg.files: a cycle of layers."""
    pkg = _write(tmp_path, {
        "pkg/__init__.py": "from .measurement.fields import measure\nfrom .files.runfile import load\n",
        "pkg/model.py": "",
        "pkg/files/__init__.py": "",
        "pkg/files/runfile.py": "from ..model import Frame\n",
        "pkg/files/exporter.py": "from ..measurement.kernels import assign\n",
        "pkg/measurement/__init__.py": "",
        "pkg/measurement/kernels.py": "from .. import model\n",
        "pkg/measurement/fields.py": "from ..files.runfile import load\n",
    })
    assert module_cycles(pkg) == []
    assert subpackage_cycles(pkg) == [["pkg.files", "pkg.measurement"]]
    (pkg / "files" / "exporter.py").write_text("from ..model import Frame\n")
    assert subpackage_cycles(pkg) == []


# ------------------------------------------------------------------ sizes

#: the most lines a module may have, and a function (its ``def`` line to its last, nested functions included)
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 100

#: justified exceptions, each ``path`` (a module) or ``path::Class.function`` with its reason. Only code
#: that cannot be split by idea belongs here: a numba kernel that must stay one function for the compiler
#: (a loop over pairs whose body, called as a function, would not be inlined), a table of data. An entry
#: whose code is back under the limit fails the test, so the list only shrinks. None is needed today.
ALLOWED: dict[str, str] = {}


def _functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, node) of every function in ``tree``, methods as ``Class.name``, nested ones as
    ``outer.inner``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield prefix + node.name, node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def sizes(package: Path = PACKAGE) -> dict[str, int]:
    """``path`` -> lines of each module and ``path::name`` -> lines of each function over the limits."""
    found = {}
    for path in sorted(package.rglob("*.py")):
        text = path.read_text()
        where = str(path.relative_to(package.parent))
        lines = len(text.splitlines())
        if lines > MAX_MODULE_LINES:
            found[where] = lines
        for name, node in _functions(ast.parse(text)):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES:
                found[f"{where}::{name}"] = length
    return found


def size_problems(package: Path = PACKAGE, allowed=()) -> list[str]:
    """Each module over :data:`MAX_MODULE_LINES` and function over :data:`MAX_FUNCTION_LINES` lines but
    those ``allowed``, and each ``allowed`` entry no longer over its limit."""
    over = sizes(package)
    bad = [f"{where}: {n} lines (the limit: {MAX_FUNCTION_LINES if '::' in where else MAX_MODULE_LINES})"
           for where, n in over.items() if where not in allowed]
    bad += [f"{where}: an allowed exception no longer over the limit (remove it from ALLOWED)"
            for where in allowed if where not in over]
    return bad


def test_modules_and_functions_are_short():
    assert size_problems(allowed=ALLOWED) == []


def test_the_size_check_finds_long_code(tmp_path):
    """A module of 501 lines and a method of 101 fail; one of 500 and a function of 100 pass; an allowed
    exception passes, and one back under the limit is named."""
    def function(name: str, lines: int, indent: str = "") -> str:  # its def line, then lines - 1 of body
        return f"{indent}def {name}():\n" + "".join(f"{indent}    x{k} = {k}\n" for k in range(lines - 1))

    pkg = _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/short.py": "\n" * 500,
        "pkg/long.py": "\n" * 501,
        "pkg/f.py": function("fits", 100) + "\n\nclass Kernel:\n" + function("loop", 101, "    "),
        "pkg/numba.py": function("kernel", 101),
    })
    assert sizes(pkg) == {"pkg/f.py::Kernel.loop": 101, "pkg/long.py": 501, "pkg/numba.py::kernel": 101}
    assert size_problems(pkg, allowed={"pkg/numba.py::kernel": "one loop for the compiler",
                                       "pkg/short.py": "was long"}) == [
        "pkg/f.py::Kernel.loop: 101 lines (the limit: 100)", "pkg/long.py: 501 lines (the limit: 500)",
        "pkg/short.py: an allowed exception no longer over the limit (remove it from ALLOWED)"]
