"""The house's rules, read from the source: one-way imports, exudyn in one module."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "hingebody"


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the package that ``name`` imports: at module level, lazily inside a function, or
    for types only under ``if TYPE_CHECKING:`` (a circle for types is a circle too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            for alias in node.names:
                target = f"{base}.{alias.name}"
                out.add(target if target in modules else base)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m in modules and m != name}


def test_no_module_of_the_package_imports_itself_back():
    modules = _modules()
    graph = {m: _imports(m, p, modules) for m, p in modules.items()}
    cycles = []

    def visit(m: str, path: list[str]) -> None:
        for n in sorted(graph[m]):
            if n in path:
                cycles.append(" → ".join(path[path.index(n):] + [n]))
            elif n not in done:
                visit(n, path + [n])
        done.add(m)
    done: set[str] = set()
    for m in sorted(graph):
        if m not in done:
            visit(m, [m])
    assert not cycles, f"import cycles: {'; '.join(cycles)}"


def test_identification_never_imports_calibration_and_only_the_engine_imports_exudyn():
    modules = _modules()
    for m, p in modules.items():
        tree = ast.parse(p.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and not n.level}
        relative = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level}
        if m != "hingebody.engine":
            assert not any(x == "exudyn" or x.startswith("exudyn.") for x in names), m
        if m.startswith("hingebody.identification"):
            assert not any("calibration" in x for x in names | relative), m
