"""The package's import graph, read statically (ast over kfdqn/**/*.py): no import
circles, and every room imports only the rooms docs/architecture.md allows it.

Every `import` counts, at the top of a module or inside a function (a function-local
import is still a dependency, and the issue found circles hidden behind them); imports
under `if TYPE_CHECKING:` do not (they never run). A "room" is a subpackage or a
top-level module of kfdqn (`kfdqn.training`, `kfdqn.config`, `kfdqn.errors`);
`kfdqn` itself is the package facade (kfdqn/__init__.py).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "kfdqn"
DOC = ROOT / "docs" / "architecture.md"
FACADE = "kfdqn"

def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imported(module: str, is_package: bool, node: ast.Import | ast.ImportFrom,
              known: set[str]) -> list[str]:
    """The kfdqn modules an import statement loads (the deepest known name of each)."""
    if isinstance(node, ast.Import):
        targets = [alias.name for alias in node.names]
    else:
        if node.level:
            base = module.split(".") if is_package else module.split(".")[:-1]
            base = base[:len(base) - node.level + 1]
            prefix = ".".join(base + ([node.module] if node.module else []))
        else:
            prefix = node.module or ""
        # `from kfdqn.export import diff` loads the submodule kfdqn.export.diff.
        targets = [f"{prefix}.{alias.name}" if f"{prefix}.{alias.name}" in known else prefix
                   for alias in node.names]
    found = []
    for target in targets:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target.startswith(FACADE):
            found.append(target)
    return found


def _graphs() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(every import, the imports inside functions): module → the kfdqn modules."""
    files = {_module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}
    known = set(files)
    graph: dict[str, set[str]] = {}
    local: dict[str, set[str]] = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        graph[name], local[name] = set(), set()
        for node, in_function in _run_imports(tree):
            targets = set(_imported(name, path.name == "__init__.py", node, known)) - {name}
            graph[name] |= targets
            if in_function:
                local[name] |= targets
    return graph, local


def _run_imports(node: ast.AST, in_function: bool = False
                 ) -> list[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import statement below `node` that can run, with whether it is inside a
    function: at any depth, but not in the body of an `if TYPE_CHECKING:`."""
    found: list[tuple[ast.Import | ast.ImportFrom, bool]] = []
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            # the `else:` of `if TYPE_CHECKING:` runs; wrap it so that its own
            # statements are looked at, not only their children
            found += _run_imports(ast.Module(body=child.orelse, type_ignores=[]), in_function)
            continue
        if isinstance(child, ast.Import | ast.ImportFrom):
            found.append((child, in_function))
        found += _run_imports(child, in_function or isinstance(
            child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda))
    return found


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else FACADE


def _rooms(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    rooms: dict[str, set[str]] = defaultdict(set)
    for module, targets in graph.items():
        rooms[_room(module)]  # every room, also one that imports nothing
        for target in targets:
            if _room(target) != _room(module):
                rooms[_room(module)].add(_room(target))
    return dict(rooms)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                connect(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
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

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return found


def _allowed() -> dict[str, set[str]]:
    """The table of docs/architecture.md's "Rooms" section: `| room | may import |`."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split("## Rooms", 1)[1].split("\n## ", 1)[0]
    allowed: dict[str, set[str]] = {}
    for line in section.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].startswith("`"):
            continue
        room = cells[0].strip("`").removeprefix("kfdqn.") or FACADE
        allowed[room] = {name.removeprefix("kfdqn.") or FACADE
                         for name in re.findall(r"`([\w.]+)`", cells[1])}
    return allowed


GRAPH, LOCAL = _graphs()
ROOMS = _rooms(GRAPH)

# Where importing kfdqn code inside a function is deliberate, for start-up time
# (docs/architecture.md, "Imports sit at the top of a module"): the CLI's command
# bodies, the Python API and the facade, the lazy attributes of kfdqn.fuzzy and
# kfdqn.deploy, and kfdqn.envs.trust's env lookup (gymnasium, only for a header that
# names an env). The rooms of the other engineers at work on issue 18 and on
# `kfdqn distill` are theirs to settle.
LAZY_MODULES = ("kfdqn", "kfdqn.api", "kfdqn.fuzzy", "kfdqn.deploy", "kfdqn.envs.trust")
LAZY_ROOMS = ("cli",)
OTHERS_ROOMS = ("dsl", "lsp", "distill")


def test_the_graph_sees_function_local_imports():
    # kfdqn.cli.train_cmd imports kfdqn.training.run inside the command, for start-up time.
    assert "kfdqn.training.run" in LOCAL["kfdqn.cli.train_cmd"]
    assert "kfdqn.training.run" in GRAPH["kfdqn.cli.train_cmd"]
    assert "kfdqn.training.run" in GRAPH["kfdqn.training.evaluate"]
    assert "kfdqn.training.run" not in LOCAL["kfdqn.training.evaluate"]


def test_kfdqn_code_is_imported_inside_a_function_only_where_that_is_deliberate():
    stray = sorted(f"{module} imports {target} inside a function"
                   for module, targets in LOCAL.items() for target in targets
                   if module not in LAZY_MODULES
                   and _room(module) not in (*LAZY_ROOMS, *OTHERS_ROOMS))
    assert stray == []


def test_no_module_imports_itself_back():
    assert _cycles(GRAPH) == []


def test_rooms_import_only_what_the_architecture_doc_allows():
    allowed = _allowed()
    assert set(ROOMS) <= set(allowed), f"rooms missing from {DOC.name}: " \
        f"{sorted(set(ROOMS) - set(allowed))}"
    wrong = sorted((room, target) for room, targets in ROOMS.items() for target in targets
                   if target not in allowed[room])
    assert wrong == []


def test_the_allowed_directions_have_no_circle():
    # Read as a graph, the doc's table must itself be one direction of dependency.
    assert _cycles(_allowed()) == []



def test_the_dsl_imports_nothing_else_of_kfdqn_and_no_torch():
    # The language stands alone: kfdqn lint, the language server and the grammar tests
    # use it without torch. kfdqn.errors (plain exception classes, importing nothing)
    # is the one shared room below it.
    assert ROOMS["dsl"] <= {"errors"}
    assert ROOMS["errors"] == set()
    heavy = []
    for path in sorted((PACKAGE / "dsl").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            heavy += [f"{path.name}:{node.lineno}" for name in names
                      if name.split(".")[0] == "torch"]
    assert heavy == []
