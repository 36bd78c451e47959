"""The package layout: imports only downward and without cycles, public names resolve, no second
copy of a module under a bare top-level name, every subpackage installed.

The layers, bottom to top: ``winglap.tracks`` and ``winglap.aero`` (0), ``winglap.ocp`` (1),
``winglap.studies`` (2), and the command line, ``winglap.cli`` with the other modules of
``winglap/`` (3).  ``winglap`` itself (lazy names only), ``winglap._lazy`` (every package
``__init__`` uses the lazy-export helper) and ``winglap.progress`` (the progress bars of the long
phases) and ``winglap.blas`` (the OpenBLAS thread counts, for the lap solve and the viscous
model's Jacobian), which import nothing of winglap, sit below them all.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
BARE = ("ocp", "aero", "tracks", "studies")
LAYERS = {"winglap.tracks": 0, "winglap.aero": 0, "winglap.ocp": 1, "winglap.studies": 2}
COMMAND_LINE_LAYER = 3  # winglap.cli, winglap.__main__ and the rest of winglap/
BASE = ("winglap", "winglap._lazy", "winglap.progress", "winglap.blas", "winglap.cache")
BASE_LAYER = -1


@dataclass(frozen=True)
class Import:
    """One import statement of a module: the winglap modules it loads, and whether at import time."""

    target: str  # the dotted name as written, made absolute
    modules: tuple[str, ...]  # winglap modules it loads (packages, submodules, lazy-export targets)
    at_import_time: bool  # False inside a function body (a lazy import) or under ``if TYPE_CHECKING:``
    line: int


def package_dirs() -> dict[str, Path]:
    """Package name -> its folder, from pyproject's ``package-dir`` mapping (the root packages)."""
    return {name: ROOT / folder for name, folder in SETUPTOOLS["package-dir"].items()}


def module_files() -> dict[str, Path]:
    """Every module of the package by dotted name (``winglap.ocp.car`` for ``ocp/car/__init__.py``)."""
    roots = package_dirs()
    out: dict[str, Path] = {}
    for name, folder in roots.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            if "__pycache__" in rel.parts or not _in_packages(folder, path.parent):
                continue
            parts = [p for p in rel.parts if p != "__init__"]
            dotted = ".".join([name, *parts])
            if any(len(n) > len(name) and (dotted + ".").startswith(n + ".") for n in roots):
                continue  # a nested mapping owns it
            out[dotted] = path
    return out


def _in_packages(root: Path, folder: Path) -> bool:
    """True if every folder from ``root`` down to ``folder`` has an ``__init__.py``."""
    while True:
        if not (folder / "__init__.py").is_file():
            return False
        if folder == root:
            return True
        folder = folder.parent


def layer(module: str) -> int:
    """The layer of a winglap module: its package's in LAYERS, else the base or the command line's."""
    if module in BASE:
        return BASE_LAYER
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len, default=None)
    return COMMAND_LINE_LAYER if best is None else LAYERS[best]


def lazy_exports(package: str, files: dict[str, Path]) -> dict[str, str]:
    """A package's ``_EXPORTS`` (public name -> absolute module), read from its ``__init__`` source."""
    path = files.get(package)
    if path is None or path.name != "__init__.py":
        return {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets):
            table = ast.literal_eval(node.value)
            return {k: importlib.util.resolve_name(v, package) for k, v in table.items()}
    return {}


def _with_parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def imports_of(module: str, files: dict[str, Path]) -> list[Import]:
    """The import statements of ``module`` with the winglap modules each one loads."""
    path = files[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[Import] = []

    def loaded(target: str, names: tuple[str, ...]) -> tuple[str, ...]:
        mods = [m for m in _with_parents(target) if m in files]
        exports = lazy_exports(target, files)
        for n in names:
            sub = f"{target}.{n}"
            if sub in files:
                mods.append(sub)
            elif n in exports:
                mods.extend(m for m in _with_parents(exports[n]) if m in files)
        return tuple(dict.fromkeys(mods))

    class Visitor(ast.NodeVisitor):
        depth = 0

        def visit_FunctionDef(self, node):
            self.depth += 1
            self.generic_visit(node)
            self.depth -= 1

        visit_AsyncFunctionDef = visit_FunctionDef

        def visit_If(self, node):
            test = node.test
            if getattr(test, "id", getattr(test, "attr", None)) == "TYPE_CHECKING":  # never run
                self.depth += 1
                for child in node.body:
                    self.visit(child)
                self.depth -= 1
                for child in node.orelse:
                    self.visit(child)
            else:
                self.generic_visit(node)

        def visit_Import(self, node):
            for alias in node.names:
                found.append(Import(alias.name, loaded(alias.name, ()), self.depth == 0, node.lineno))

        def visit_ImportFrom(self, node):
            if node.level:
                base = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
            else:
                base = node.module
            names = tuple(a.name for a in node.names)
            found.append(Import(base, loaded(base, names), self.depth == 0, node.lineno))

        def visit_Call(self, node):  # importlib.import_module("name"[, package])
            func = node.func
            named = getattr(func, "attr", getattr(func, "id", None))
            if named == "import_module" and node.args and isinstance(node.args[0], ast.Constant):
                target = node.args[0].value
                if target.startswith("."):
                    target = importlib.util.resolve_name(target, package)
                found.append(Import(target, loaded(target, ()), self.depth == 0, node.lineno))
            self.generic_visit(node)

    Visitor().visit(ast.parse(path.read_text(), filename=str(path)))
    return found


@pytest.fixture(scope="module")
def files() -> dict[str, Path]:
    return module_files()


@pytest.fixture(scope="module")
def graph(files) -> dict[str, list[Import]]:
    return {m: imports_of(m, files) for m in files}


def test_the_layout_is_found(files):
    for name in ("winglap.cli", "winglap.tracks", "winglap.aero.design", "winglap.ocp.solver.lap",
                 "winglap.studies.wedge.study"):
        assert name in files, name


def test_the_import_reader_sees_relative_lazy_and_bare_imports(tmp_path):
    """The checks below rest on this reader: a relative import, an upward import inside a
    function, one under ``if TYPE_CHECKING:`` and a bare top-level name are all reported."""
    (tmp_path / "x.py").write_text("from typing import TYPE_CHECKING\nfrom . import y\n"
                                   "if TYPE_CHECKING:\n    from winglap.studies import optimise\n"
                                   "def f():\n    from winglap.ocp.solver import lap\n    import ocp.solve\n")
    fake = {m: tmp_path / "x.py" for m in ("winglap.aero.x", "winglap.aero.y", "winglap.ocp.solver.lap",
                                           "winglap.studies.optimise")}
    imps = {imp.target: imp for imp in imports_of("winglap.aero.x", fake)}
    assert imps["winglap.aero"].modules == ("winglap.aero.y",) and imps["winglap.aero"].at_import_time
    assert imps["winglap.ocp.solver"].modules == ("winglap.ocp.solver.lap",)
    assert not imps["winglap.ocp.solver"].at_import_time and layer("winglap.ocp.solver.lap") > layer("winglap.aero.x")
    assert not imps["winglap.studies"].at_import_time and imps["winglap.studies"].modules == ("winglap.studies.optimise",)
    assert "ocp.solve" in imps


def test_imports_only_run_downward(files, graph):
    """No module imports a higher layer, at import time or inside a function."""
    bad = [f"{files[m].relative_to(ROOT)}:{imp.line}: {m} (layer {layer(m)}) imports {t} (layer {layer(t)})"
           for m, imps in graph.items() for imp in imps for t in imp.modules
           if not t.startswith(m + ".") and layer(t) > layer(m)]
    assert not bad, "\n".join(bad)


def test_no_bare_top_level_imports(files, graph):
    """``ocp``, ``aero``, ``tracks``, ``studies`` would load a second copy of the modules."""
    bad = [f"{files[m].relative_to(ROOT)}:{imp.line}: {imp.target}"
           for m, imps in graph.items() for imp in imps if imp.target.split(".")[0] in BARE]
    assert not bad, "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        comp.append(top)
                        if top == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(edges[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def test_no_import_cycle(graph):
    """The modules loaded at import time form no cycle (a module's own parent packages excluded:
    they are initialised before it)."""
    edges = {m: {t for imp in imps if imp.at_import_time for t in imp.modules
                 if t != m and not m.startswith(t + ".")}
             for m, imps in graph.items()}
    assert not _cycles(edges), _cycles(edges)


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def _packages(files: dict[str, Path]) -> list[str]:
    return sorted(m for m, p in files.items() if p.name == "__init__.py")


def test_every_public_name_resolves(files):
    """Every name in every package's ``__all__`` is there (the lazy exports point at real names)."""
    missing = []
    for name in _packages(files):
        package = importlib.import_module(name)
        for attr in getattr(package, "__all__", ()):
            try:
                getattr(package, attr)
            except (AttributeError, ImportError) as exc:
                missing.append(f"{name}.{attr}: {exc}")
    assert not missing, "\n".join(missing)


def test_no_bare_module_names_after_importing_everything(files, tmp_path):
    """In a fresh interpreter started in the repository (where the bare folders are importable),
    importing every module and building the command line leaves no ``ocp``/``aero``/``tracks``/
    ``studies`` in ``sys.modules``."""
    modules = sorted(m for m in files if not m.endswith(".__main__"))
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n"
            "    importlib.import_module(m)\n"
            "import winglap.cli\n"
            "winglap.cli.build_parser()\n"
            f"print(sorted(n for n in sys.modules if n.split('.')[0] in {BARE!r}))\n")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]", p.stdout


def test_every_subpackage_is_listed_in_pyproject(files):
    """A folder with an ``__init__.py`` that pyproject does not list is missing from a wheel."""
    listed = set(SETUPTOOLS["packages"])
    found = set(_packages(files))
    assert found - listed == set(), f"not in [tool.setuptools] packages: {sorted(found - listed)}"
    assert listed - found == set(), f"listed but no such package folder: {sorted(listed - found)}"


def _copy_source(dest: Path) -> Path:
    """The checkout without its git data and build products (a build must not write into the repository)."""
    ignore = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                                    ".hypothesis", "*-out", "out")
    return Path(shutil.copytree(ROOT, dest, ignore=ignore))


def test_a_non_editable_install_works_outside_the_repository(tmp_path):
    """``pip install .`` into a fresh venv (the system's packages visible for the dependencies), then
    the command and the public API from a folder outside the repository."""
    venv = tmp_path / "venv"
    made = subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                          capture_output=True, text=True, timeout=300)
    python = venv / "bin" / "python"
    if made.returncode != 0 or not python.exists():
        pytest.skip(f"python -m venv failed: {made.stderr.strip()[-300:]}")
    if subprocess.run([python, "-m", "pip", "--version"], capture_output=True, timeout=120).returncode != 0:
        pytest.skip("pip is not available in a new venv")
    src = _copy_source(tmp_path / "src")
    pip = subprocess.run([python, "-m", "pip", "install", "--no-deps", "-q", str(src)],
                         capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert pip.returncode == 0, pip.stdout + pip.stderr
    away = tmp_path / "elsewhere"
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    listed = subprocess.run([venv / "bin" / "winglap", "track", "list"], capture_output=True, text=True,
                            timeout=300, cwd=away, env=env)
    assert listed.returncode == 0 and "synthetic-3100" in listed.stdout, listed.stderr
    code = ("import winglap, winglap.ocp\n"
            "from winglap import LapOCP, default_car\n"
            "default_car()\n"  # the car's parameter file is installed as package data
            "print(winglap.__file__)\nprint(winglap.ocp.__file__)\n")
    run = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=300, cwd=away, env=env)
    assert run.returncode == 0, run.stderr
    for line in run.stdout.split():
        assert Path(line).resolve().is_relative_to(venv.resolve()), f"{line} is not the installed copy"
