"""The package's import structure (DESIGN.md, "Layer order"): no import circle between its modules, and no
module importing one of a higher layer.

Reference: DESIGN.md's layer order (the contract, parsed from the document, not from the code) and the
import statements of every module, read from the source with ``ast`` (module level and inside functions
alike: an import in a function is a dependency too).  Each test failed on main before issue 26: the one
circle ``plot/stability`` -> ``report/html`` -> ``plot`` (``check_report_folder`` lived in ``report/html``),
and ``sim/_jit_cache`` -> ``sim/kernels`` -> ``sim/_layout`` -> ``sim/_jit_cache`` (``cache_is_cold``
imported the kernels).
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "amb_validate"
#: the result objects' views (DESIGN.md): in these methods an import may reach the view layers
VIEW_METHODS = {"plot", "save", "show", "_repr_png_", "_repr_html_", "write_outputs",
                "export"}  # Identification.export: its report folder (save() writes its netCDF alone)
VIEW_LAYERS = {"plot", "report"}


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        is_init = parts[-1] == "__init__"
        if is_init:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_init)
    return out


def _imports(path: Path, module: str, is_init: bool):
    """(imported name, the innermost enclosing function or None, line) of every import statement."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []

    def visit(node, function):
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else function
            if isinstance(child, ast.Import):
                found.extend((a.name, function, child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = module.split(".") if is_init else module.split(".")[:-1]
                    base = base[: len(base) - child.level + 1]
                    source = ".".join(base + ([child.module] if child.module else []))
                else:
                    source = child.module or ""
                found.extend((f"{source}.{a.name}", function, child.lineno) for a in child.names)
            visit(child, inner)

    visit(tree, None)
    return found


def _target(name: str, modules) -> str | None:
    """The package module an imported name lies in (the longest prefix that is a module)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        candidate = ".".join(parts[:i])
        if candidate in modules:
            return candidate
    return None


def _graph():
    modules = _modules()
    edges = defaultdict(list)
    for module, (path, is_init) in modules.items():
        for name, function, line in _imports(path, module, is_init):
            target = _target(name, modules)
            if target is not None and target != module:
                edges[module].append((target, function, line))
    return modules, edges


def _layer_order() -> list[str]:
    """DESIGN.md's "Layer order" line: the layers' names in backticks, lowest first."""
    text = (REPO / "DESIGN.md").read_text(encoding="utf-8")
    line = next(ln for ln in text.splitlines() if ln.startswith("Layer order"))
    chain = re.search(r"`\w+`(?: < `\w+`)+", line).group(0)
    return re.findall(r"`(\w+)`", chain)


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "amb_validate"


def _circles(modules, edges) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w, _f, _l in edges.get(v, ()):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for module in modules:
        if module not in index:
            connect(module)
    return circles


def _upward(order, modules, edges) -> list[str]:
    """Every import of a module of a higher layer (``order``: lowest first), except a result's view
    method reaching the view layers."""
    rank = {name: i for i, name in enumerate(order)}
    units = {_unit(m) for m in modules} - {"__main__"}
    assert units <= set(rank), f"units missing from DESIGN.md's layer order: {sorted(units - set(rank))}"
    wrong = []
    for module, targets in edges.items():
        u = _unit(module)
        if u == "__main__":
            continue
        for target, function, line in targets:
            v = _unit(target)
            if v == u or rank[v] <= rank[u]:
                continue
            if function in VIEW_METHODS and v in VIEW_LAYERS:
                continue  # a result's .plot()/.save(): the documented exception
            wrong.append(f"{module}:{line} ({function or 'module level'}) imports {target}")
    return wrong


def test_no_import_circle_between_the_modules():
    modules, edges = _graph()
    circles = _circles(modules, edges)
    assert not circles, f"import circles: {circles}"


def test_no_module_imports_a_higher_layer():
    order = _layer_order()
    assert len(order) > 20 and len(set(order)) == len(order), order
    modules, edges = _graph()
    wrong = _upward(order, modules, edges)
    assert not wrong, "lower layers importing higher ones:\n" + "\n".join(wrong)


def test_the_walker_sees_a_circle_and_an_upward_import(tmp_path, monkeypatch):
    """The walker itself, on a package of four modules: report/html imports plot/views at module level and
    plot/views imports report/html inside a function (a circle); model/a imports plot inside a function
    (upward), model/b inside ``plot`` (a view method: allowed).  A walker that saw nothing would pass the
    two tests above on any code."""
    import sys

    package = tmp_path / "amb_validate"
    for sub in ("plot", "report", "model"):
        (package / sub).mkdir(parents=True)
        (package / sub / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "report" / "html.py").write_text("from amb_validate.plot import views\n")
    (package / "plot" / "views.py").write_text("def f():\n    from amb_validate.report.html import x\n")
    (package / "model" / "a.py").write_text("def g():\n    from amb_validate.plot import views\n")
    (package / "model" / "b.py").write_text("class R:\n    def plot(self):\n        from amb_validate.plot import views\n")
    this = sys.modules[__name__]
    monkeypatch.setattr(this, "REPO", tmp_path)
    monkeypatch.setattr(this, "PACKAGE", package)
    modules, edges = _graph()
    assert ("amb_validate.report.html", "f", 2) in edges["amb_validate.plot.views"]
    assert _circles(modules, edges) == [["amb_validate.plot.views", "amb_validate.report.html"]]
    wrong = _upward(["amb_validate", "model", "plot", "report"], modules, edges)
    assert sorted(wrong) == ["amb_validate.model.a:2 (g) imports amb_validate.plot.views",
                             "amb_validate.plot.views:2 (f) imports amb_validate.report.html"], wrong
