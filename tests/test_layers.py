"""The package's floors: who may import whom, no cycles, no imports hidden in functions.

Floors, lowest first (README, "Architecture"); the folder graph reads, top to bottom,
benchmarks -> granlmp -> reference_sim and analysis:

* ``granlmp.errors``: the one exception base; imports nothing, and every floor may import it;
* ``reference_sim``: the exact engine; imports nothing of the project;
* ``analysis`` (installed as ``granlmp.analysis``): imports only itself and ``granlmp.errors``;
* the contract, ``granlmp.{scene,lattice,placement,rundir,checkpoint,paths}``: itself and errors;
* the engines' adapters, ``granlmp.reference`` and ``granlmp.lammps``: the contract, analysis
  and (for ``granlmp.reference``) reference_sim, never each other;
* ``granlmp.runs``, the one way to run a scene: the engines through their adapters (loaded in
  the function that runs them), the contract;
* ``granlmp.workflows``: runs and everything below it, never the command line;
* ``granlmp.api`` and ``granlmp.cli``: everything in the package; the command line is the only
  module besides ``granlmp.runs`` that imports project code inside its functions;
* ``benchmarks``: everything; nothing of the package imports it.

The import graph is read from the source with :mod:`ast`, so an import inside a
function counts as much as one at the top.
"""

import ast
import pathlib
import re

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("granlmp", "reference_sim", "analysis", "benchmarks")
CONTRACT = {"granlmp", "granlmp.scene", "granlmp.lattice", "granlmp.placement", "granlmp.rundir", "granlmp.checkpoint",
            "granlmp.paths", "granlmp.provenance"}
#: Modules that may import project code inside a function: the command line (each subcommand
#: loads only what it runs) and the run (each engine is loaded only by the runs that use it).
LAZY = {"granlmp.cli", "granlmp.runs"}


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    if parts[0] == "analysis":  # installed as granlmp.analysis (pyproject.toml, package-dir)
        parts = ["granlmp", *parts]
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
    if module == "granlmp.errors":
        return "errors"
    if module in CONTRACT:
        return "contract"
    if module in ("granlmp.cli", "granlmp.api"):
        return "cli"
    if module == "granlmp.runs":
        return "runs"
    for prefix, layer in (("granlmp.analysis", "analysis"), ("granlmp.lammps", "lammps"),
                          ("granlmp.reference", "adapter"), ("granlmp.workflows", "workflows"),
                          ("reference_sim", "reference"), ("benchmarks", "benchmarks")):
        if module == prefix or module.startswith(prefix + "."):
            return layer
    raise AssertionError(f"{module}: no layer")


BELOW = {"errors": set(), "reference": set(), "analysis": {"errors"}, "contract": {"errors"}}
BELOW["lammps"] = {"contract", "analysis", "errors"}
BELOW["adapter"] = {"contract", "analysis", "reference", "errors"}
BELOW["runs"] = {"lammps", "adapter", "contract", "analysis", "errors"}
BELOW["workflows"] = BELOW["runs"] | {"runs", "analysis"}
BELOW["cli"] = BELOW["workflows"] | {"workflows"}
BELOW["benchmarks"] = BELOW["cli"] | {"cli", "reference"}
ALLOWED = {layer: below | {layer} for layer, below in BELOW.items()}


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
                     if inside and m not in LAZY})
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


def test_reference_sim_imports_nothing_of_the_package_and_no_workflow_imports_the_command_line():
    _, graph = _graph()
    wrong = sorted({f"{m} imports {t}" for m, edges in graph.items() for t, _, _ in edges
                    if (m.startswith("reference_sim") and not t.startswith("reference_sim"))
                    or (m.startswith("granlmp.workflows") and t == "granlmp.cli")
                    or (not m.startswith("benchmarks") and t.startswith("benchmarks"))})
    assert not wrong, "\n".join(wrong)


def test_one_module_writes_the_manifest():
    """manifest.json is written by granlmp.runs alone (the engines only write their outputs)."""
    writers = []
    for name, path in _modules().items():
        text = path.read_text()
        if name != "granlmp.runs" and ("manifest_file" in text and ("write_json(" in text or "write_text(" in text)
                                       and "write_json(rd.manifest_file" in text or "write_manifest" in text):
            writers.append(name)
    assert not writers, writers
    assert "write_json(rd.manifest_file" in (REPO / "granlmp" / "runs.py").read_text()


def test_no_workflow_starts_the_command_line_or_writes_a_hidden_scene():
    for path in sorted((REPO / "granlmp" / "workflows").glob("*.py")):
        text = path.read_text()
        assert '"granlmp.cli"' not in text and "scene.toml\"" not in text.replace("f\".{", ""), path
        assert not re.search(r"^(import|from) subprocess", text, re.M), f"{path.name} starts a process of its own"


def test_no_package_module_is_over_600_lines():
    long = [f"{p.relative_to(REPO)}: {n}" for pkg in ("granlmp", "reference_sim", "analysis", "benchmarks")
            for p in sorted((REPO / pkg).rglob("*.py")) if (n := len(p.read_text().splitlines())) > 600]
    assert not long, "\n".join(long)


def test_the_readme_architecture_names_every_module():
    """The README's architecture section stays true to the code: every module of the rooms
    (not the thin bench_*.py launchers) is named there, as `name` in its room's row or by its
    dotted path in the diagram."""
    readme = (REPO / "README.md").read_text()
    arch = readme[readme.index("## Architecture"):readme.index("## Tests")]
    missing = []
    for room in ("granlmp", "granlmp/lammps", "granlmp/reference", "granlmp/workflows", "analysis", "analysis/measure",
                 "analysis/stats", "analysis/theory", "analysis/fitting", "reference_sim", "benchmarks"):
        for path in sorted((REPO / room).glob("*.py")):
            if path.stem.startswith(("__", "bench_")):
                continue
            dotted = _module_name(path)
            if f"`{path.stem}`" not in arch and f"`{path.stem} " not in arch and dotted not in arch:
                missing.append(f"{room}/{path.name}")
    assert not missing, f"modules the README's architecture section does not name: {missing}"
