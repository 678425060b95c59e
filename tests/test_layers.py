"""The package's layers: who may import whom, no cycles, no imports hidden in functions.

Layers, lowest first (README, "Architecture"):

* the contract, ``granlmp.{scene,lattice,placement,rundir,checkpoint,paths}``: imports only itself;
* ``analysis``: imports only itself (frames, arrays and numbers; never a run directory);
* the engines, ``reference_sim`` and ``granlmp.lammps``: the contract and analysis, never
  each other and never a workflow;
* ``granlmp.workflows``: everything below;
* ``benchmarks``: everything below the command line;
* ``granlmp.cli``: everything; the only module that imports project code inside its
  functions (each subcommand loads only what it runs).

The import graph is read from the source with :mod:`ast`, so an import inside a
function counts as much as one at the top.
"""

import ast
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("granlmp", "reference_sim", "analysis", "benchmarks")
CONTRACT = {"granlmp", "granlmp.scene", "granlmp.lattice", "granlmp.placement", "granlmp.rundir", "granlmp.checkpoint",
            "granlmp.paths"}


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def _resolve(name: str, modules) -> str | None:
    """The project module an imported name belongs to (``a.b.c`` -> the longest known prefix)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        candidate = ".".join(parts[:k])
        if candidate in modules:
            return candidate
    return None


def _imports(path: pathlib.Path, modules):
    """(imported module, line, inside a function) for every project import of ``path``."""
    tree = ast.parse(path.read_text())
    in_function = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(sub) for sub in ast.walk(node) if sub is not node)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name, modules)
            if target is not None:
                out.append((target, node.lineno, id(node) in in_function))
    return out


def _layer(module: str) -> str:
    if module in CONTRACT:
        return "contract"
    if module == "granlmp.cli":
        return "cli"
    for prefix, layer in (("granlmp.lammps", "lammps"), ("granlmp.workflows", "workflows"),
                          ("reference_sim", "reference"), ("analysis", "analysis"),
                          ("benchmarks", "benchmarks")):
        if module == prefix or module.startswith(prefix + "."):
            return layer
    raise AssertionError(f"{module}: no layer")


ALLOWED = {
    "contract": {"contract"},
    "analysis": {"analysis"},
    "reference": {"reference", "analysis", "contract"},
    "lammps": {"lammps", "analysis", "contract"},
    "workflows": {"workflows", "reference", "lammps", "analysis", "contract"},
    "benchmarks": {"benchmarks", "workflows", "reference", "lammps", "analysis", "contract"},
    "cli": {"cli", "benchmarks", "workflows", "reference", "lammps", "analysis", "contract"},
}


def _graph():
    modules = _modules()
    return modules, {m: _imports(p, modules) for m, p in modules.items()}


def test_every_import_runs_downward():
    _, graph = _graph()
    upward = sorted({f"{m} imports {t} (line {line})" for m, edges in graph.items() for t, line, _ in edges
                     if _layer(t) not in ALLOWED[_layer(m)]})
    assert not upward, "\n".join(upward)


def test_no_project_import_is_hidden_in_a_function_outside_the_command_line():
    _, graph = _graph()
    hidden = sorted({f"{m} line {line}: {t}" for m, edges in graph.items() for t, line, inside in edges
                     if inside and m != "granlmp.cli"})
    assert not hidden, "\n".join(hidden)


def test_the_import_graph_has_no_cycle():
    _, graph = _graph()
    edges = {m: sorted({t for t, _, _ in e if t != m and not (m.startswith(t + ".") and
                                                              m.rsplit(".", 1)[0] == t)})
             for m, e in graph.items()}
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in edges.get(m, ()):
            if state.get(t) == 1:
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(cycles)


def test_no_package_module_is_over_600_lines():
    long = [f"{p.relative_to(REPO)}: {n}" for pkg in ("granlmp", "reference_sim", "analysis")
            for p in sorted((REPO / pkg).rglob("*.py")) if (n := len(p.read_text().splitlines())) > 600]
    assert not long, "\n".join(long)


def test_the_readme_architecture_names_every_module():
    """The README's architecture section stays true to the code: every module of the rooms
    (not the thin bench_*.py launchers) is named there, as `name` in its room's row or by its
    dotted path in the diagram."""
    readme = (REPO / "README.md").read_text()
    arch = readme[readme.index("## Architecture"):readme.index("## Tests")]
    missing = []
    for room in ("granlmp", "granlmp/lammps", "granlmp/workflows", "analysis", "reference_sim", "benchmarks"):
        for path in sorted((REPO / room).glob("*.py")):
            if path.stem.startswith(("__", "bench_")):
                continue
            dotted = ".".join((*room.split("/"), path.stem))
            if f"`{path.stem}`" not in arch and f"`{path.stem} " not in arch and dotted not in arch:
                missing.append(f"{room}/{path.name}")
    assert not missing, f"modules the README's architecture section does not name: {missing}"
