"""The house rules of the layout, checked on the source: who may import whom, and no outside folder.

- ``learner`` (the paper's method) imports none of ``zenoh``, ``executor``, ``robot_models``,
  ``pft``;
- ``executor`` (the controller) imports none of ``zenoh``, ``learner``, ``pft``;
- ``robot_models`` imports none of ``learner``, ``executor``, ``pft``, ``zenoh``;
- only ``pft`` itself, ``tests`` and ``benchmarks`` import ``pft`` (the running system);
- ``benchmarks`` import nothing from ``tests``;
- no file of the project refers to a folder beside the clone (a clone stands alone).

Every module is parsed (``ast``), never imported: relative imports are resolved against the
module's package, and imports inside functions, under ``TYPE_CHECKING`` and through
``importlib.import_module`` / ``__import__`` with a literal name count like any other.
"""

from __future__ import annotations

import ast
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LIBRARY_RULES = {
    "learner": ("zenoh", "executor", "robot_models", "pft"),
    "executor": ("zenoh", "learner", "pft"),
    "robot_models": ("learner", "executor", "pft", "zenoh"),
}
"""Library package -> top-level packages it must not import."""

PFT_IMPORTERS = ("pft", "tests", "benchmarks", "examples")
"""The only top-level folders whose code may import ``pft``."""

SKIPPED_FOLDERS = {"__pycache__", "demo_out", "bench_out", "build", "dist", "node_modules"}
"""Folders that hold no source of the project (hidden folders, ``.venv`` among them, too)."""

TEXT_SUFFIXES = {".py", ".md", ".toml", ".cfg", ".ini", ".txt", ".json5", ".sh", ".service"}
"""Files searched for references to a folder beside the clone (besides ``Makefile``)."""

FOLDER = "shared"
"""The name of the folder of the project's makers that lies beside their clone."""

BESIDE_THE_CLONE = (
    re.compile(r"\.\.[/\\]" + FOLDER + r"\b"),  # the parent folder, then the folder
    re.compile(r"(?<![\w./-])" + FOLDER + "/"),  # the folder as the start of a path
    re.compile(r"""["']""" + FOLDER + r"""["']"""),  # the folder as a path component string
)
"""How a reference to the ``shared`` folder beside the clone is written."""


@dataclass(frozen=True)
class Import:
    """One import statement (or a literal ``importlib.import_module`` call) of a module.

    Attributes:
        file: the module's file, relative to the project.
        line: the line of the import.
        module: the absolute dotted name imported (relative imports resolved).
    """

    file: str
    line: int
    module: str

    @property
    def top(self) -> str:
        """The top-level package imported."""
        return self.module.split(".")[0]

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: imports {self.module}"


def _skipped(path: Path) -> bool:
    parts = path.relative_to(ROOT).parts[:-1]
    return any(p.startswith(".") or p in SKIPPED_FOLDERS or p.endswith(".egg-info") for p in parts)


def project_files(suffixes: set[str], under: Path = ROOT) -> Iterator[Path]:
    """The project's files below ``under`` with one of ``suffixes``, in path order."""
    for path in sorted(under.rglob("*")):
        if path.is_file() and path.suffix in suffixes and not _skipped(path):
            yield path


def module_name(path: Path, root: Path = ROOT) -> str:
    """The dotted name of the module in ``path`` (``learner/io/lasa.py`` -> ``learner.io.lasa``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(path: Path, root: Path, level: int, module: str | None) -> str:
    """The absolute name of ``from <level dots><module> import ...`` in the module at ``path``."""
    if level == 0:
        return module or ""
    package = module_name(path, root).split(".")
    if path.name != "__init__.py":
        package.pop()
    base = package[: len(package) - (level - 1)] if level - 1 <= len(package) else []
    return ".".join([*base, *([module] if module else [])])


def imports(path: Path, root: Path = ROOT) -> list[Import]:
    """Every import of the module at ``path``, anywhere in it, in source order."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    file = path.relative_to(root).as_posix()
    found: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [Import(file, node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(path, root, node.level, node.module)
            if node.module is None:  # from . import a, b: the names are modules of the package
                found += [Import(file, node.lineno, f"{base}.{a.name}") for a in node.names]
            else:
                found.append(Import(file, node.lineno, base))
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            first = node.args[0]
            if name in ("import_module", "__import__") and isinstance(first, ast.Constant):
                if isinstance(first.value, str) and not first.value.startswith("."):
                    found.append(Import(file, node.lineno, first.value))
    return sorted(found, key=lambda i: i.line)


def forbidden(paths: Iterator[Path], tops: set[str], root: Path = ROOT) -> list[str]:
    """The imports of ``tops`` (top-level names) in the modules at ``paths``, as messages."""
    return [str(i) for path in paths for i in imports(path, root) if i.top in tops]


def _report(what: str, found: list[str]) -> str:
    return f"{what}:\n  " + "\n  ".join(found)


@pytest.mark.parametrize("library", sorted(LIBRARY_RULES))
def test_libraries_import_only_what_their_layer_allows(library: str) -> None:
    banned = set(LIBRARY_RULES[library])
    modules = list(project_files({".py"}, ROOT / library))
    assert modules, f"no modules found in {library}/"
    found = forbidden(iter(modules), banned)
    assert not found, _report(f"{library} must not import {', '.join(sorted(banned))}", found)


def test_only_the_running_system_tests_and_benchmarks_import_pft() -> None:
    outside = (
        p for p in project_files({".py"}) if p.relative_to(ROOT).parts[0] not in PFT_IMPORTERS
    )
    found = forbidden(outside, {"pft"})
    assert not found, _report("only pft, tests and benchmarks may import pft", found)


def test_benchmarks_import_nothing_from_tests() -> None:
    # The tests' helper modules are importable by their bare names under pytest (rootdir
    # insertion), so those names count as well as the ``tests`` package itself.
    helpers = {p.stem for p in project_files({".py"}, ROOT / "tests")} | {"tests"}
    found = forbidden(project_files({".py"}, ROOT / "benchmarks"), helpers)
    assert not found, _report("benchmarks must not import from tests/", found)


def test_no_file_refers_to_a_folder_beside_the_clone() -> None:
    files = [*project_files(TEXT_SUFFIXES), ROOT / "Makefile"]
    found = []
    for path in files:
        if path == Path(__file__).resolve() or not path.exists():
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if any(p.search(line) for p in BESIDE_THE_CLONE):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:120]}")
    message = f"a clone must stand alone; these refer to {os.pardir}/{FOLDER}"
    assert not found, _report(message, found)


MARKDOWN_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
"""A Markdown link or image: ``[text](target)``."""


def _docs() -> list[Path]:
    return sorted((ROOT / "docs").glob("*.md"))


def test_links_of_the_readme_and_docs_stay_inside_the_repo() -> None:
    found = []
    for page in [ROOT / "README.md", ROOT / "deploy" / "README.md", *_docs()]:
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for target in MARKDOWN_LINK.findall(line):
                if target.startswith(("http://", "https://", "mailto:", "#")):
                    continue
                path = (page.parent / target.split("#")[0]).resolve()
                if not path.is_relative_to(ROOT) or not path.exists():
                    found.append(f"{page.relative_to(ROOT)}:{number}: {target}")
    assert not found, _report("links to files that are not in the repo", found)


def test_the_docs_index_lists_every_page() -> None:
    index = (ROOT / "docs" / "README.md").read_text(encoding="utf-8")
    listed = {Path(target).name for target in MARKDOWN_LINK.findall(index)}
    missing = [p.name for p in _docs() if p.name != "README.md" and p.name not in listed]
    assert not missing, f"docs/README.md does not link {', '.join(missing)}"


# --------------------------------------------------------------------------------------------
# the scanner, by hand


def test_the_scanner_resolves_relative_and_counts_hidden_imports(tmp_path: Path) -> None:
    package = tmp_path / "learner" / "io"
    package.mkdir(parents=True)
    (tmp_path / "learner" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("from . import lasa\n")
    module = package / "reader.py"
    module.write_text(
        "from __future__ import annotations\n"
        "from typing import TYPE_CHECKING\n"
        "from ..errors import LearnerError\n"
        "from .safe_json import load_json\n"
        "if TYPE_CHECKING:\n"
        "    from executor.state import Status\n"
        "def later():\n"
        "    import zenoh.ext\n"
        "    return importlib.import_module('pft.codec')\n"
    )
    assert [(i.line, i.module) for i in imports(module, tmp_path)] == [
        (1, "__future__"),
        (2, "typing"),
        (3, "learner.errors"),
        (4, "learner.io.safe_json"),
        (6, "executor.state"),
        (8, "zenoh.ext"),
        (9, "pft.codec"),
    ]
    assert [i.module for i in imports(package / "__init__.py", tmp_path)] == ["learner.io.lasa"]
    found = forbidden(iter([module]), {"zenoh", "executor", "pft"}, tmp_path)
    assert found == [
        "learner/io/reader.py:6: imports executor.state",
        "learner/io/reader.py:8: imports zenoh.ext",
        "learner/io/reader.py:9: imports pft.codec",
    ]


def test_the_folder_pattern_by_hand() -> None:
    def refers(line: str) -> bool:
        return any(p.search(line) for p in BESIDE_THE_CLONE)

    up = f"{os.pardir}/{FOLDER}"
    assert refers(f"see `{up}/DESIGN.md`")
    assert refers(f'ROOT.parent / "{FOLDER}" / "data"')
    assert refers(f"the data set lies beside the project ({FOLDER}/ next to the clone)")
    assert refers(f'Path("x") / "{FOLDER}/data/lasa"')
    assert not refers("Zenoh's shared memory is off")
    assert not refers("pft/bus/shared_state.py, /dev/shm/ and learner/shared/ stay allowed")
