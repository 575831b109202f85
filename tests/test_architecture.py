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
