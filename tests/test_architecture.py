"""The package rule, checked on every import statement (ast, function-local ones included):

- nothing in ``console/`` names ``backends`` or ``panels``, except the command line
  (``console/cli.py``, the composition root) and ``console/__main__.py``;
- nothing in ``backends/`` names ``panels``, and nothing in ``panels/`` names ``backends``.

So the dependencies run one way: panels -> console <- backends, and only the command line
composes them. Also: the repository is self-contained, no file refers to documents outside it.
"""
from __future__ import annotations

import ast
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("console", "backends", "panels")
# package -> the packages its modules must not import, and the modules exempt from that
RULES = {
    "console": ({"backends", "panels"}, {"console/cli.py", "console/__main__.py"}),
    "backends": ({"panels"}, set()),
    "panels": ({"backends"}, set()),
}


def module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path``: ``import a.b``, ``from a import
    b`` (as ``a`` and ``a.b``), relative imports resolved, ``importlib.import_module("a")`` and
    ``__import__("a")`` with a literal name."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = module_name(path, root)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def violations(root: Path = ROOT) -> list[str]:
    bad = []
    for pkg, (forbidden, exempt) in RULES.items():
        for path in sorted((root / pkg).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel in exempt:
                continue
            for line, mod in imported_modules(path, root):
                top = mod.split(".")[0]
                if top in forbidden:
                    bad.append(f"{rel}:{line} imports {mod}")
    return bad


def test_dependencies_run_one_way():
    assert violations() == []


def test_the_check_sees_every_kind_of_import(tmp_path):
    """The checker itself: a function-local import, a from-import, a relative import and an
    importlib call into a forbidden package are all found; the exempt command line is not."""
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "console" / "ok.py").write_text("import numpy\nfrom console import states\nfrom . import loop\n")
    (tmp_path / "console" / "cli.py").write_text("from backends.sim import SimBackend\nimport panels.server\n")
    (tmp_path / "console" / "local.py").write_text("def f():\n    from panels.server import serve\n    return serve\n")
    (tmp_path / "console" / "plain.py").write_text("import backends.sim as b\n")
    (tmp_path / "console" / "dyn.py").write_text("import importlib\nm = importlib.import_module('panels.status')\n")
    (tmp_path / "backends" / "rel.py").write_text("from ..panels import status\n")
    (tmp_path / "backends" / "fine.py").write_text("from console.runtime.backend import Backend\nfrom . import sim_model\n")
    assert sorted(violations(tmp_path)) == sorted([
        "backends/rel.py:1 imports panels",
        "backends/rel.py:1 imports panels.status",
        "console/dyn.py:2 imports panels.status",
        "console/local.py:2 imports panels.server",
        "console/local.py:2 imports panels.server.serve",
        "console/plain.py:1 imports backends.sim",
    ])


# -- self-contained: no reference to documents outside the repository ----------------------
# built from parts, so that this guard does not itself cite what it forbids
FORBIDDEN_REFS = tuple(a + b for a, b in (("SPEC", ".md"), ("DESIGN", ".md"), ("../", "shared"), ("DESIGN", ":")))
TEXT_SUFFIXES = {".py", ".md", ".json", ".toml", ".sh"}


def repository_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
        files = [ROOT / f for f in out]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file but the venv
        files = [p for p in ROOT.rglob("*") if ".venv" not in p.parts and ".git" not in p.parts]
    return [p for p in files if p.is_file() and (p.suffix in TEXT_SUFFIXES or p.parent.name == ".ci")]


def test_no_references_outside_the_repository():
    files = repository_files()
    assert any(p.name == "README.md" for p in files) and any(p.suffix == ".py" for p in files)
    this = Path(__file__).resolve()
    bad = []
    for path in files:
        if path.resolve() == this:  # names the strings it looks for
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for ref in FORBIDDEN_REFS:
                if ref in line:
                    bad.append(f"{path.relative_to(ROOT)}:{n}: {ref}")
    assert bad == [], "references to documents outside the repository (use docs/method.md or the README):\n" \
        + "\n".join(bad)


# -- the layers of console/: each imports only the layers below it ---------------------------
# model < law < tasks < runtime < recording < runs < the top modules (cli, __main__, results)
LAYERS = ("model", "law", "tasks", "runtime", "recording", "runs")
TOP_MODULES = {"__init__", "__main__", "cli", "results"}
TOP_RANK = len(LAYERS)


def layer_rank(module: str) -> int | None:
    """Rank of a ``console.*`` module in the layer order; None outside console/."""
    parts = module.split(".")
    if parts[0] != "console":
        return None
    if len(parts) == 1:
        return TOP_RANK
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else TOP_RANK


def upward_imports(root: Path = ROOT) -> list[str]:
    bad = []
    for path in sorted((root / "console").rglob("*.py")):
        here = module_name(path, root)
        mine = layer_rank(here)
        for line, mod in imported_modules(path, root):
            theirs = layer_rank(mod)
            if theirs is not None and mod != "console" and theirs > mine:
                bad.append(f"{path.relative_to(root)}:{line} imports {mod} (a layer above)")
    return bad


def test_layers_import_only_downward():
    assert upward_imports() == []


def test_console_top_level_is_the_layers_and_a_handful_of_entry_points():
    top = {p.stem for p in (ROOT / "console").glob("*.py")}
    assert top <= TOP_MODULES, f"modules at console/'s top that belong in a layer: {sorted(top - TOP_MODULES)}"
    rooms = {p.name for p in (ROOT / "console").iterdir() if (p / "__init__.py").exists()}
    assert rooms == set(LAYERS)


def test_every_room_says_in_two_lines_what_lives_there():
    for room in [ROOT / "console" / name for name in LAYERS] + [ROOT / "backends", ROOT / "panels"]:
        tree = ast.parse((room / "__init__.py").read_text())
        doc = ast.get_docstring(tree, clean=True)
        assert doc, f"{room.name}/__init__.py has no docstring"
        assert len(doc.strip().splitlines()) <= 2, f"{room.name}/__init__.py: say it in two lines"
        assert "import" in doc.lower(), f"{room.name}/__init__.py: say what it may import"


# -- no import circle over console/, backends/, panels/ (function-local imports count) --------
def project_modules(root: Path = ROOT) -> dict[str, Path]:
    return {module_name(p, root): p for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the project modules it imports (``from a import b`` counts as ``a.b`` when
    ``a.b`` is a module, else as ``a``)."""
    mods = project_modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        targets = {m for _, m in imported_modules(path, root) if m in mods and m != name}
        # a package __init__ named only as the parent of a submodule import is not an edge
        graph[name] = {t for t in targets if not any(o.startswith(t + ".") for o in targets)
                       or (mods[t].name != "__init__.py")}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        comp.append(top)
                        if top == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph.get(child, ())))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def test_no_import_circle():
    assert cycles(import_graph()) == []


def test_the_circle_check_finds_a_circle_through_a_function_local_import(tmp_path):
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "backends" / "a.py").write_text("from backends import b\n")
    (tmp_path / "backends" / "b.py").write_text("def f():\n    from backends.c import x\n")
    (tmp_path / "backends" / "c.py").write_text("import backends.a\nx = 1\n")
    (tmp_path / "panels" / "d.py").write_text("import backends.a\n")
    assert cycles(import_graph(tmp_path)) == [["backends.a", "backends.b", "backends.c"]]


# -- no private name crosses a module boundary ------------------------------------------------
PRIVATE_CHECKED = PACKAGES + ("bench", "tests", "scripts")


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_uses(root: Path = ROOT) -> list[str]:
    """``from project.mod import _x`` and ``alias._x`` where ``alias`` names a project module."""
    bad = []
    for pkg in PRIVATE_CHECKED:
        for path in sorted((root / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text())
            aliases: set[str] = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES + ("bench",) \
                        or isinstance(node, ast.ImportFrom) and node.level:
                    for a in node.names:
                        if _private(a.name):
                            bad.append(f"{path.relative_to(root)}:{node.lineno} imports {a.name}")
                        aliases.add(a.asname or a.name)
                elif isinstance(node, ast.Import):
                    for a in node.names:
                        if a.name.split(".")[0] in PACKAGES + ("bench",):
                            aliases.add(a.asname or a.name.split(".")[0])
            for node in ast.walk(tree):
                if isinstance(node, ast.Attribute) and _private(node.attr):
                    base = node.value
                    while isinstance(base, ast.Attribute):
                        base = base.value
                    if isinstance(base, ast.Name) and base.id in aliases and isinstance(node.value, (ast.Name, ast.Attribute)) \
                            and _names_a_module(node.value, aliases):
                        bad.append(f"{path.relative_to(root)}:{node.lineno} uses {ast.unparse(node)}")
    return sorted(set(bad))


def _names_a_module(value: ast.expr, aliases: set[str]) -> bool:
    """Whether ``value`` is an imported module alias or a dotted path from one whose parts are
    all lower-case module-like names (so ``R._File`` counts and ``obj._cache`` does not)."""
    parts = ast.unparse(value).split(".")
    return parts[0] in aliases and all(p.islower() or p.isupper() or "_" in p for p in parts) \
        and not any(p[:1].isupper() for p in parts[1:])


def test_no_private_name_crosses_a_module():
    assert private_uses() == []


# -- function-local imports only where an optional dependency loads lazily --------------------
def unexplained_local_imports(root: Path = ROOT) -> list[str]:
    bad = []
    for pkg in PACKAGES + ("bench",):
        for path in sorted((root / pkg).rglob("*.py")):
            lines = path.read_text().splitlines()
            tree = ast.parse("\n".join(lines))
            for fn in ast.walk(tree):
                if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        said = " ".join(lines[max(0, node.lineno - 2):node.end_lineno]).lower()
                        if "lazy" not in said:
                            bad.append(f"{path.relative_to(root)}:{node.lineno}")
    return sorted(set(bad))


def test_function_local_imports_say_why():
    """An import inside a function hides a circle unless it loads something optional or heavy
    lazily; those say so in a ``# lazy: why`` comment on the line or the one above."""
    assert unexplained_local_imports() == []


# -- every from-import names something that exists (function-local ones too) -----------------
def unresolved_from_imports(root: Path = ROOT) -> list[str]:
    """``from project.mod import name`` where ``mod`` fails to import or has no ``name``: a
    function-local one only fails when its function first runs, so it is checked here."""
    import importlib  # lazy: only this check imports every module of the project

    bad = []
    for pkg in PRIVATE_CHECKED:
        for path in sorted((root / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if not (isinstance(node, ast.ImportFrom) and node.module and not node.level
                        and node.module.split(".")[0] in PACKAGES + ("bench",)):
                    continue
                try:
                    mod = importlib.import_module(node.module)
                except Exception as e:  # noqa: BLE001 - reported, whatever it is
                    bad.append(f"{path.relative_to(root)}:{node.lineno} {node.module}: {e}")
                    continue
                for a in node.names:
                    if a.name == "*" or hasattr(mod, a.name):
                        continue
                    try:
                        importlib.import_module(f"{node.module}.{a.name}")
                    except ImportError:
                        bad.append(f"{path.relative_to(root)}:{node.lineno} {node.module} has no {a.name}")
    return bad


def test_every_from_import_resolves():
    assert unresolved_from_imports() == []
