"""The shape of the code, checked: short modules, no import cycles, request validation without GL."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("renderer", "server")
MAX_PYTHON_LINES = 400
MAX_JS_LINES = 250


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def top_level_imports(tree: ast.Module, known: set[str]) -> set[str]:
    """Modules of `known` a module imports when it is imported: module-level statements (inside if and
    try too), not function bodies (lazy imports) and not ``if TYPE_CHECKING:`` blocks."""
    found: set[str] = set()

    def visit(statements: list[ast.stmt]) -> None:
        for node in statements:
            if isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                    visit(block)
            elif isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names if alias.name in known)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module in known:
                    found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in known)

    visit(tree.body)
    return found


def import_graph() -> dict[str, set[str]]:
    paths = {module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}
    known = set(paths)
    return {name: top_level_imports(ast.parse(path.read_text()), known) - {name} for name, path in paths.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a path of module names, or None (depth-first search with colours)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                return stack[stack.index(child):] + [child]
            if child not in state and (cycle := visit(child)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycle_among_the_renderers_and_the_servers_modules():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_modules_are_short():
    python = {p: len(p.read_text().splitlines()) for package in PACKAGES for p in (ROOT / package).rglob("*.py")}
    javascript = {p: len(p.read_text().splitlines()) for p in (ROOT / "web").rglob("*.js")}
    long_python = {str(p.relative_to(ROOT)): n for p, n in python.items() if n > MAX_PYTHON_LINES}
    long_js = {str(p.relative_to(ROOT)): n for p, n in javascript.items() if n > MAX_JS_LINES}
    assert not long_python, f"Python modules over {MAX_PYTHON_LINES} lines: {long_python}"
    assert not long_js, f"JS modules over {MAX_JS_LINES} lines: {long_js}"


def test_request_validation_imports_without_moderngl():
    """renderer.request, the method catalogue and the lights work where moderngl cannot be imported."""
    script = (
        "import sys\n"
        "class Refuse:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('moderngl', 'glcontext'):\n"
        "            raise ImportError(f'{name} is made unimportable by this test')\n"
        "sys.meta_path.insert(0, Refuse())\n"
        "import renderer.request as request, renderer.layout as layout\n"
        "from renderer.methods import describe_methods\n"
        "from renderer.lights import light_schema\n"
        "r = request.parse_request({'vpl_count': 64, 'lights': [{'type': 'point'}], 'method': 'reference'})\n"
        "assert r.light_view_count == 6 and describe_methods() and light_schema()\n"
        "assert 'moderngl' not in sys.modules\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
