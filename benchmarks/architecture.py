"""The house's layers, from the sources: the import graph and the page that draws it.

`python benchmarks/architecture.py` rewrites docs/architecture.md's generated blocks: the modules of each
layer and the layer graph (Mermaid), both read from the imports (`graph`). tests/test_architecture.py
holds the layers to their rules with the same functions, and tests/test_docs.py checks the page is current.

Layers, lowest first (a module may import its own layer and those below it):
  model    the robot, its exact model and basis, the trajectory, the simplification and its bounds,
           the pruning's mathematics, and the utilities they share (generator/*.py but those below);
  laws     the control laws and their gains and registry (generator/control);
  codegen  the IR, the lowering, the printers and what emits the files (ir, lowering, printer, fixed, reference, sensing, emit, package, report);
  host     the plant, the sampled loop and its check, the C builds and the emulator (firmware_sim);
  app      the commands' workflows over the pipeline (generator/app, generator/cli.py, generator/__main__.py).
Every import counts, also one inside a function; `if TYPE_CHECKING:` blocks do not (annotations only, never run).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODEGEN = {"generator.ir", "generator.lowering", "generator.printer", "generator.fixed", "generator.emit", "generator.report",
           "generator.reference", "generator.drive", "generator.package"}
ORDER = ("model", "laws", "codegen", "host", "app")


def layer(module: str) -> str:
    if module.startswith("firmware_sim"):
        return "host"
    if module.startswith("generator.app") or module in ("generator.cli", "generator.__main__"):
        return "app"
    if module.startswith("generator.control"):
        return "laws"
    if module in CODEGEN:
        return "codegen"
    return "model"


def modules() -> dict[str, Path]:
    out = {}
    for pkg in ("generator", "firmware_sim"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _runtime_nodes(tree: ast.AST):
    """Every node but those under `if TYPE_CHECKING:`."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and isinstance(child.test, ast.Name) and child.test.id == "TYPE_CHECKING":
                todo.extend(child.orelse)
                continue
            todo.append(child)


def graph() -> dict[str, set[str]]:
    mods = modules()

    def known(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    g: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _runtime_nodes(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([node.module] if node.module else []))
                # `from pkg import name`: the submodule pkg.name when there is one, else pkg itself
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                k = known(t)
                if k is not None and k != name:
                    g[name].add(k)
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iteratively)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in g:
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = counter[0]; counter[0] += 1; stack.append(root); on.add(root)  # noqa: E702
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]; counter[0] += 1; stack.append(w); on.add(w)  # noqa: E702
                    work.append((w, iter(sorted(g[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop(); on.discard(x); comp.append(x)  # noqa: E702
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def private_uses(module: str) -> list[str]:
    """The private names of other modules `module` uses: `from x import _name`, and `alias._name` where the
    alias is bound to one of the project's modules by an import."""
    mods = modules()
    path = mods[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    aliases, bad = {}, []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in mods:
                    aliases[a.asname or a.name.split(".")[0]] = a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    bad.append(f"{base}.{a.name}")
                elif f"{base}.{a.name}" in mods:
                    aliases[a.asname or a.name] = f"{base}.{a.name}"
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__") and aliases[node.value.id] != module):
            bad.append(f"{aliases[node.value.id]}.{node.attr}")
    return sorted(set(bad))



LABELS = {"model": "model: robot, dynamics, basis, simplify, bounds, prune", "laws": "laws: control/ (registry, symbolic steps)",
          "codegen": "codegen: lowering, ir, printer, fixed, emit", "host": "host: firmware_sim (plant, loop, cbuild, QEMU)",
          "app": "app: spec, pipeline, generate, verify, demo, ops, pareto, paper, cli"}


def blocks() -> dict[str, str]:
    """The page's generated blocks: "layers" (a table of each layer's modules) and "graph" (Mermaid, the layer edges)."""
    g = graph()
    rows = ["| layer | modules |", "|---|---|"]
    for lay in ORDER:
        names = sorted(m for m in g if layer(m) == lay)
        rows.append(f"| {lay} | {', '.join(f'`{n}`' for n in names)} |")
    edges = sorted({(layer(a), layer(b)) for a, t in g.items() for b in t if layer(a) != layer(b)},
                   key=lambda e: (ORDER.index(e[0]), ORDER.index(e[1])))
    mer = ["```mermaid", "flowchart TD"] + [f'    {lay}["{LABELS[lay]}"]' for lay in reversed(ORDER)]
    mer += [f"    {a} --> {b}" for a, b in edges] + ["```"]
    count = sum(len(t) for t in g.values())
    up = sum(ORDER.index(b) > ORDER.index(a) for a, b in edges)
    summary = (f"{len(g)} modules, {count} imports between them, {len(edges)} edges between layers, {up} of them upward; "
               f"import cycles: {len(cycles(g))}.")
    return {"layers": "\n".join(rows) + "\n", "graph": "\n".join(mer) + "\n\n" + summary + "\n"}


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    from benchmarks.docgen import write_blocks

    write_blocks("architecture.md", blocks())
    print("wrote docs/architecture.md")
