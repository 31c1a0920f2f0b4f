"""The package's shape: every module listed and reachable from `egait`, and no import circles."""

import ast
import pathlib
import pkgutil

import egait

PACKAGE = pathlib.Path(egait.__file__).parent


def _modules() -> list[str]:
    """Every module and subpackage of egait by its dotted name ("egait.hw.runner")."""
    return sorted(m.name for m in pkgutil.walk_packages([str(PACKAGE)], prefix="egait."))


def test_all_lists_every_module_and_each_is_reachable_as_an_attribute():
    top = {m.split(".")[1] for m in _modules()}
    assert sorted(egait.__all__) == sorted(top)
    for name in egait.__all__:
        assert getattr(egait, name).__name__ == f"egait.{name}"


def _imports(path: pathlib.Path, name: str, is_package: bool) -> set[str]:
    """egait modules `name` imports: at module level and in functions alike (a lazy import that
    runs back up is a circle too); `if TYPE_CHECKING:` blocks are not imports at run time."""
    tree = ast.parse(path.read_text())
    base = name if is_package else name.rpartition(".")[0]
    found = set()

    def visit(node):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", None)) == "TYPE_CHECKING":
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base.split(".")[: len(base.split(".")) - node.level + 1]
                mod = ".".join(parts + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # `from egait import env`
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def test_no_import_circles():
    modules = set(_modules())
    graph = {}
    for name in modules:
        rel = pathlib.Path(*name.split(".")[1:])
        is_package = (PACKAGE / rel).is_dir()
        path = PACKAGE / rel / "__init__.py" if is_package else PACKAGE / rel.with_suffix(".py")
        if name == "egait":
            continue
        graph[name] = {m for m in _imports(path, name, is_package) if m in modules and m != name and m != "egait"}
    # a package's __init__ that only re-exports lazily is no edge; a cycle is a path back to the start
    circles = []
    for start in sorted(graph):
        stack = [(start, [start])]
        seen = set()
        while stack:
            node, path = stack.pop()
            for nxt in graph.get(node, ()):
                if nxt == start:
                    circles.append(path + [start])
                elif nxt not in seen and nxt > start:  # each circle reported once, from its smallest module
                    seen.add(nxt)
                    stack.append((nxt, path + [nxt]))
    assert circles == [], "\n".join(" → ".join(c) for c in circles)
