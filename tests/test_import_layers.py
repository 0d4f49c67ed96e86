"""lpvgen/ reads as the pipeline: packages in one order, arrows only downward, no circle, no private name shared.

The graph is read from the source (``ast``), with every import: at module level, inside functions, and
``importlib.import_module("lpvgen....")`` with a literal name. A module's package is its first name under
``lpvgen``; ``lpvgen/__init__.py`` (the public facade) and ``lpvgen/__main__.py`` sit above all of them.
"""

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "lpvgen"

#: The packages of lpvgen/, bottom first (README.md, "Layout"): each may import only those before it.
LAYERS = ("runtime", "linear", "models", "spec", "solvers", "synthesis", "certificate", "artifact", "pipeline",
          "analysis", "codegen", "cosim", "cli")


def module_names() -> dict[str, Path]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


MODULES = module_names()


def _target(name: str) -> str | None:
    """The lpvgen module a dotted name lands in (``lpvgen.a.b.C`` → ``lpvgen.a.b``)."""
    while name and name not in MODULES:
        if "." not in name:
            return None
        name = name.rsplit(".", 1)[0]
    return name or None


def imports_of(module: str) -> list[tuple[str, str, int]]:
    """(imported module, imported name or "", line) of every import in ``module``, anywhere in it."""
    path = MODULES[module]
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(t, "", node.lineno) for a in node.names if (t := _target(a.name))]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                target = _target(f"{source}.{alias.name}") if f"{source}.{alias.name}" in MODULES \
                    else _target(source)
                if target:
                    found.append((target, "" if f"{source}.{alias.name}" in MODULES else alias.name,
                                  node.lineno))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "import_module" and node.args \
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            if target := _target(node.args[0].value):
                found.append((target, "", node.lineno))
    return [(t, name, line) for t, name, line in found if t.startswith("lpvgen") and t != module]


def layer_of(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return None  # the facade: above every package
    return LAYERS.index(parts[1])


def test_every_module_sits_in_a_listed_package():
    loose = [m for m in MODULES if m.count(".") == 1 and m not in ("lpvgen.__main__",)
             and MODULES[m].name != "__init__.py"]
    unlisted = sorted({m.split(".")[1] for m in MODULES if m.count(".") >= 1} - set(LAYERS) - {"__main__"})
    assert not loose, f"modules directly under lpvgen/ (put each in its stage's package): {loose}"
    assert not unlisted, f"packages missing from LAYERS (and README.md's Layout): {unlisted}"


def test_packages_import_only_packages_below_them():
    upward = []
    for module in MODULES:
        own = layer_of(module)
        if own is None:
            continue
        for target, _, line in imports_of(module):
            other = layer_of(target)
            if other is None or other > own:
                upward.append(f"{MODULES[module].relative_to(ROOT)}:{line} imports {target}")
    assert not upward, "imports that climb the layers:\n" + "\n".join(upward)


def test_the_import_graph_has_no_cycle():
    graph = defaultdict(set)
    for module in MODULES:
        graph[module] |= {target for target, _, _ in imports_of(module)}
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state and (cycle := visit(target)):
                return cycle
        path.pop()
        state[module] = 2
        return None

    for module in sorted(MODULES):
        if module not in state and (cycle := visit(module)):
            pytest.fail("import cycle: " + " -> ".join(cycle))


def test_no_private_name_is_imported_across_modules():
    shared = [f"{MODULES[m].relative_to(ROOT)}:{line} imports {name} from {target}"
              for m in MODULES for target, name, line in imports_of(m)
              if name.startswith("_") and not name.startswith("__")]
    assert not shared, "private names used outside their module:\n" + "\n".join(shared)


def private_attributes_of(module: str) -> list[tuple[str, str, int]]:
    """(module, private name, line) of every ``alias._name`` where ``alias`` is an imported lpvgen module."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in MODULES and alias.asname:
                    aliases[alias.asname] = alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                if f"{node.module}.{alias.name}" in MODULES:
                    aliases[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    return [(aliases[node.value.id], node.attr, node.lineno) for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
            and node.attr.startswith("_") and not node.attr.startswith("__")]


def test_no_private_attribute_of_another_module_is_used():
    used = [f"{MODULES[m].relative_to(ROOT)}:{line} uses {target}.{name}"
            for m in MODULES for target, name, line in private_attributes_of(m) if target != m]
    assert not used, "private names used outside their module:\n" + "\n".join(used)


def test_the_checks_see_a_planted_upward_import_and_cycle(tmp_path, monkeypatch):
    """The reader is not blind: an upward function-level import, a circle and private names are found."""
    fake = tmp_path / "lpvgen"
    (fake / "runtime").mkdir(parents=True)
    (fake / "cli").mkdir()
    for init in (fake / "__init__.py", fake / "runtime" / "__init__.py", fake / "cli" / "__init__.py"):
        init.write_text("")
    (fake / "runtime" / "a.py").write_text("def f():\n    from lpvgen.cli import b\n")
    (fake / "cli" / "b.py").write_text("from ..runtime import a\n")
    (fake / "cli" / "c.py").write_text("from lpvgen.runtime import a\nfrom lpvgen.runtime.a import _y\nx = a._hidden\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    monkeypatch.setattr(__import__(__name__), "MODULES", module_names())
    assert ("lpvgen.cli.b", "", 2) in imports_of("lpvgen.runtime.a")
    assert ("lpvgen.runtime.a", "", 1) in imports_of("lpvgen.cli.b")
    with pytest.raises(AssertionError, match="climb"):
        test_packages_import_only_packages_below_them()
    with pytest.raises(pytest.fail.Exception, match="import cycle"):
        test_the_import_graph_has_no_cycle()
    with pytest.raises(AssertionError, match="imports _y from lpvgen.runtime.a"):
        test_no_private_name_is_imported_across_modules()
    with pytest.raises(AssertionError, match="uses lpvgen.runtime.a._hidden"):
        test_no_private_attribute_of_another_module_is_used()
