"""The shape of the code: the module list in docs/architecture.md, short functions, a light CLI.

Issue 15's "done means": the documented module list matches the tree, no function body is
longer than 50 lines (the project's rule), and the command line starts without the heavy libraries.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "gesturecli"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
#: Longest function body allowed, in lines, docstring excluded (the signature does not count, so
#: the CLI's option declarations do not either).
MAX_BODY_LINES = 50
#: Bodies still over the limit, each in code another change is rewriting at the time of writing
#: (issue 25's second round left them to it): the test fails when one grows or a new one appears.
KNOWN_LONG = {"gesturecli/rosout.py::write_bag": 60}
#: Libraries the command line must not import when it starts (they are imported by the commands
#: that need them; pydantic: typer 0.29 would convert option values with it, pyproject.toml keeps < 0.29).
HEAVY = ("scipy", "matplotlib", "pybullet", "rosbags", "rich", "pydantic", "numpy", "h5py")

_LISTED = re.compile(r"^- `(gesturecli/[\w/]+\.py)`")


def package_modules() -> set[str]:
    """Every ``.py`` file under gesturecli/, as ``gesturecli/...`` paths."""
    return {p.relative_to(ROOT).as_posix() for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}


def listed_modules(text: str) -> list[str]:
    """The modules docs/architecture.md lists: list items starting with a module path."""
    return [m.group(1) for line in text.splitlines() if (m := _LISTED.match(line))]


def body_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines from the first statement after the docstring to the end of the last one."""
    body = fn.body
    first = body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        body = body[1:]
    if not body:
        return 0
    return body[-1].end_lineno - body[0].lineno + 1


def long_functions(source: str, limit: int = MAX_BODY_LINES) -> list[tuple[str, int]]:
    """``(qualified name, body lines)`` of the functions of ``source`` whose body exceeds ``limit``."""
    out = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef) and body_lines(child) > limit:
                    out.append((name, body_lines(child)))
                visit(child, name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def module_level_imports(source: str) -> set[str]:
    """Top-level package names imported when the module is imported (not inside functions or classes)."""
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
                continue
            if isinstance(child, ast.Import):
                names.update(a.name.split(".")[0] for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                names.add(child.module.split(".")[0])
            visit(child)

    visit(ast.parse(source))
    return names


# ----------------------------------------------------------------------------- the checks' own tests


def test_body_lines_counts_the_body_without_docstring_or_signature():
    source = (
        "def f(\n    a=1,\n    b=2,\n):\n"
        '    """Doc\n\n    string."""\n'
        "    x = 1\n\n    return x\n"
        "def g():\n    pass\n"
        "class C:\n    def m(self):\n" + "        y = 0\n" * 3 + "        def inner():\n            return 1\n"
    )
    fns = {n.name: n for n in ast.walk(ast.parse(source)) if isinstance(n, ast.FunctionDef)}
    assert body_lines(fns["f"]) == 3  # x = 1, a blank line, return x
    assert body_lines(fns["g"]) == 1
    assert body_lines(fns["m"]) == 5
    assert long_functions(source, limit=2) == [("f", 3), ("C.m", 5)]
    assert long_functions(source, limit=5) == []


def test_module_level_imports_skip_function_bodies():
    source = ("import numpy as np\nfrom scipy import stats\nimport os.path\ntry:\n    import rich\n"
              "except ImportError:\n    pass\nfrom . import x\n"
              "def f():\n    import matplotlib\nclass C:\n    import pybullet\n")
    assert module_level_imports(source) == {"numpy", "scipy", "os", "rich"}


def test_listed_modules_reads_list_items_only():
    text = "See `gesturecli/cli.py` here.\n- `gesturecli/a.py`: one\n- `gesturecli/sub/b.py`: two\n- other\n"
    assert listed_modules(text) == ["gesturecli/a.py", "gesturecli/sub/b.py"]


# ----------------------------------------------------------------------------- the code


def test_architecture_lists_every_module_once():
    """docs/architecture.md lists every module of gesturecli/, once, and no module that does not exist."""
    listed = listed_modules(ARCHITECTURE.read_text(encoding="utf-8"))
    tree = package_modules()
    assert len(tree) > 40, "the package's modules were not found"
    repeated = sorted({m for m in listed if listed.count(m) > 1})
    assert not repeated, f"listed more than once in {ARCHITECTURE.name}: {repeated}"
    assert not tree - set(listed), f"modules missing from {ARCHITECTURE.name}: {sorted(tree - set(listed))}"
    assert not set(listed) - tree, f"{ARCHITECTURE.name} lists modules that do not exist: {sorted(set(listed) - tree)}"


def test_readme_links_the_architecture():
    assert "(docs/architecture.md)" in (ROOT / "README.md").read_text(encoding="utf-8")


def _offenders() -> list[str]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for name, n in long_functions(path.read_text(encoding="utf-8")):
            where = f"{path.relative_to(ROOT).as_posix()}::{name}"
            if n > KNOWN_LONG.get(where, MAX_BODY_LINES):
                out.append(f"{where} ({n} lines)")
    return out


def test_no_function_body_over_50_lines():
    offenders = _offenders()
    print("\n".join(["function bodies over 50 lines (docstring excluded):", *offenders]))
    assert not offenders, f"{len(offenders)} function bodies over {MAX_BODY_LINES} lines: " + "; ".join(offenders)


def test_cli_modules_import_no_heavy_library():
    """No module of gesturecli/cli/ imports scipy, matplotlib, pybullet, rosbags at module level."""
    paths = sorted((PACKAGE / "cli").glob("*.py"))
    assert len(paths) >= 8, "the check did not find the modules of gesturecli/cli/"
    for path in paths:
        imported = module_level_imports(path.read_text(encoding="utf-8"))
        assert not imported & set(HEAVY), (path.name, sorted(imported & set(HEAVY)))
    assert "typer" in module_level_imports((PACKAGE / "cli" / "common.py").read_text(encoding="utf-8")), \
        "the check did not read the command line's imports"


def test_importing_the_cli_loads_no_heavy_library():
    """Nor does anything gesturecli/cli/ imports: a fresh interpreter imports gesturecli.cli without them."""
    code = ("import sys, gesturecli.cli\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r} + ('typer',))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["['typer']"], proc.stdout


def _imported_modules(source: str) -> set[str]:
    """Every module ``source`` imports, at any depth (deferred imports included), dotted names."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_no_private_module_of_a_dependency_is_imported():
    """No ``typer._...``, ``numpy._...``, ``click._...`` (their private layouts change between the
    versions pyproject.toml allows), no ``atexit._run_exitfuncs``, and no os._exit or gc games."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        for name in _imported_modules(source):
            parts = name.split(".")
            if parts[0] in ("typer", "numpy", "click", "h5py", "atexit") and \
                    any(p.startswith("_") for p in parts[1:]):
                offenders.append(f"{path.relative_to(ROOT).as_posix()}: {name}")
        for call in ("os._exit", "gc.disable", "gc.freeze", "_run_exitfuncs"):
            if call in source:
                offenders.append(f"{path.relative_to(ROOT).as_posix()}: {call}")
    assert not offenders, offenders


# ----------------------------------------------------------------------------- the import rules

_RULE = re.compile(r"^- (.+?) imports? (none of|only) (.+?)(?: but (.+))?$")
_NAME = re.compile(r"`([\w.]+)`")


def module_name(path: Path) -> str:
    """``gesturecli/ingest/rosbag.py`` -> ``gesturecli.ingest.rosbag`` (a package: its name)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every gesturecli module -> the gesturecli modules it imports, anywhere in its body
    (deferred imports inside functions included; ``from gesturecli import x`` is module ``x``)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                deps.update(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def _within(module: str, name: str) -> bool:
    return module == name or module.startswith(name + ".")


def import_rules(text: str) -> list[tuple[list[str], str, list[str], list[str]]]:
    """The rules of docs/architecture.md#import-rules: (modules, "none of" or "only", names, but),
    ``but`` the modules a "none of" rule still allows (``... imports none of `a` but `a.b` ``)."""
    section = text.split("## Import rules", 1)[1].split("\n## ", 1)[0]
    rules = []
    for line in section.splitlines():
        m = _RULE.match(line.strip())
        if m:
            rules.append((_NAME.findall(m.group(1)), m.group(2), _NAME.findall(m.group(3)),
                          _NAME.findall(m.group(4) or "")))
    return rules


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_import_checks_find_what_they_look_for():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    rules = import_rules("## Import rules\n\n- `x.y` imports none of `x.z`, `x.w`\n"
                         "- `p`, `q` import only `r`\n- `s` imports only nothing\n"
                         "- `v` imports none of `x`, `y` but `x.a` (a reason)\n\n## Next\n- `t` imports only `u`\n")
    assert rules == [(["x.y"], "none of", ["x.z", "x.w"], []), (["p", "q"], "only", ["r"], []),
                     (["s"], "only", [], []), (["v"], "none of", ["x", "y"], ["x.a"])]
    got = import_graph()
    assert "gesturecli.ingest.poses" in got["gesturecli.ingest.rosbag"]  # a module-level import
    assert "gesturecli.ingest.imuraw" in got["gesturecli.ingest.rosbag"]  # a deferred one
    assert "gesturecli.storage" in got["gesturecli.cli.cmd_model"]  # from gesturecli import storage, in a function
    assert "gesturecli.sampledata.writers" in got["gesturecli.sampledata.generate"]  # from a package, its module


def test_imports_follow_the_rules_of_the_architecture():
    """docs/architecture.md#import-rules, checked on every import, deferred ones included."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    rules = import_rules(text)
    assert len(rules) >= 6, "the import rules were not found in docs/architecture.md"
    graph = import_graph()
    broken = []
    for subjects, kind, names, allowed in rules:
        for module, deps in graph.items():
            if not any(_within(module, s) for s in subjects):
                continue
            for dep in sorted(deps):
                inside = any(_within(dep, n) for n in names) and not any(_within(dep, a) for a in allowed)
                if (kind == "none of" and inside) or (kind == "only" and not inside):
                    broken.append(f"{module} imports {dep} ({kind} {', '.join(names) or 'nothing'})")
    importers = sorted(m for m, deps in graph.items() if any(_within(d, "gesturecli.cli") for d in deps)
                       and not _within(m, "gesturecli.cli") and m != "gesturecli.__main__")
    assert "- no module imports `gesturecli.cli` but `gesturecli.__main__`" in text
    assert not importers, f"only gesturecli.__main__ may import gesturecli.cli (or its modules): {importers}"
    assert not broken, broken
    assert "- no import cycle" in text
    assert not cycles(graph), cycles(graph)


# ----------------------------------------------------------------------------- private names

#: ``importer <- module.name``: private names still imported from a sibling module, each with its reason.
#: (none left: gmm_em's kernels from gmm_density became public once issue 30's rewrite was in)
PRIVATE_IMPORTS_ALLOWED: dict[str, str] = {}


def private_imports(source: str, module: str, package: str) -> list[str]:
    """``module <- other.name`` for each underscore name ``source`` imports from another gesturecli
    module (``from gesturecli.x import _name``, relative imports resolved; dunders are not private)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ImportFrom):
            continue
        base = node.module or ""
        if node.level:
            up = package.split(".")[: len(package.split(".")) - node.level + 1]
            base = ".".join(up + ([node.module] if node.module else []))
        if not _within(base, "gesturecli") or base == module:
            continue
        found += [f"{module} <- {base}.{a.name}" for a in node.names
                  if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_private_imports_finds_what_it_looks_for():
    source = ("from gesturecli.ingest.finish import _finish, check_clocks\nfrom .cardan import _CONJUGATE\n"
              "from gesturecli.a import __version__\nfrom os import _exit\n"
              "def f():\n    from gesturecli.b import _late\n")
    assert private_imports(source, "gesturecli.ingest.clocks", "gesturecli.ingest") == [
        "gesturecli.ingest.clocks <- gesturecli.ingest.finish._finish",
        "gesturecli.ingest.clocks <- gesturecli.ingest.cardan._CONJUGATE",
        "gesturecli.ingest.clocks <- gesturecli.b._late"]
    assert private_imports("from gesturecli.x import _own\n", "gesturecli.x", "gesturecli") == []


def test_no_private_name_is_imported_from_another_module():
    """A helper two modules share is public (documented, no underscore) or lives where it is used;
    the few left are listed in :data:`PRIVATE_IMPORTS_ALLOWED` with their reason."""
    found, read = [], 0
    for path in sorted(PACKAGE.rglob("*.py")):
        name = module_name(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found += private_imports(path.read_text(encoding="utf-8"), name, package)
        read += 1
    assert read > 50, "the check did not read the package"
    new = sorted(set(found) - set(PRIVATE_IMPORTS_ALLOWED))
    assert not new, f"private names imported from another module (make them public or move them): {new}"
    stale = sorted(set(PRIVATE_IMPORTS_ALLOWED) - set(found))
    assert not stale, f"PRIVATE_IMPORTS_ALLOWED lists imports that are gone: {stale}"
