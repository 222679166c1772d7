"""The house's structure, on the checkout's source: no import cycle anywhere, and the contracts of
``[tool.importlinter]`` in pyproject.toml (the layers of synth, what each library may import).

`lint-imports` checks the same contracts in .ci/run on the installed wheel (the repository's folders
become natsynth.synth, natsynth.mjcf_export and natsynth.validate only once installed, so grimp
cannot read them from the checkout). Here every import statement counts: module-level,
function-level and ``if TYPE_CHECKING:`` ones alike, since each is an edge a reader follows.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = {"natsynth": "natsynth", "natsynth.synth": "synth", "natsynth.mjcf_export": "mjcf_export",
           "natsynth.validate": "validate"}
CONTRACTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]


def _modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the project: dotted name -> (file, is a package)."""
    out = {}
    for name, folder in FOLDERS.items():
        for p in (ROOT / folder).rglob("*.py"):
            rel = p.relative_to(ROOT / folder).with_suffix("").parts
            if name == "natsynth" and rel[0] == "examples":
                continue
            pkg = rel[-1] == "__init__"
            out[".".join([name, *(rel[:-1] if pkg else rel)])] = (p, pkg)
    return out


MODULES = _modules()


def _targets(module: str, is_pkg: bool, node: ast.Import | ast.ImportFrom) -> Iterable[str]:
    """The project modules an import statement loads (``from a import b``: ``a.b`` when that is a
    module, else ``a``); names outside the project are dropped."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            here = module.split(".") if is_pkg else module.split(".")[:-1]
            here = here[: len(here) - (node.level - 1)]
            base = ".".join(here + ([node.module] if node.module else []))
        subs = [f"{base}.{a.name}" for a in node.names]
        names = [s for s in subs if s in MODULES] or [base]
        if len(names) < len(subs) and base not in names:
            names.append(base)
    for n in names:
        while n and n not in MODULES:
            n = n.rpartition(".")[0]
        if n and n != module:
            yield n


def _dynamic(module: str, is_pkg: bool, node: ast.Call) -> ast.Import | ast.ImportFrom | None:
    """``importlib.import_module("a.b")`` / ``import_module(".b", __package__)`` /
    ``__import__("a")`` with a literal name, as the import statement it amounts to."""
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
    if name not in ("import_module", "__import__") or not node.args \
            or not isinstance(node.args[0], ast.Constant) or not isinstance(node.args[0].value, str):
        return None
    target = node.args[0].value
    level = len(target) - len(target.lstrip("."))
    if level:
        return ast.ImportFrom(module=target[level:] or None, names=[], level=level)
    return ast.Import(names=[ast.alias(name=target)])


def _edges(module: str, is_pkg: bool, source: str) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            node = _dynamic(module, is_pkg, node)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.update(_targets(module, is_pkg, node))
    return out


def _graph() -> dict[str, set[str]]:
    return {m: _edges(m, is_pkg, path.read_text()) for m, (path, is_pkg) in MODULES.items()}


GRAPH = _graph()


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _chain(graph: dict[str, set[str]], sources: set[str], targets: set[str],
           skip: set[tuple[str, str]] = frozenset()) -> list[str] | None:
    """A shortest import chain from any of ``sources`` into ``targets`` (breadth first), edges in
    ``skip`` left out; None when there is none."""
    prev = {s: None for s in sources}
    frontier = sorted(sources)
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w in prev or (v, w) in skip:
                    continue
                prev[w] = v
                if w in targets:
                    chain = [w]
                    while prev[chain[-1]] is not None:
                        chain.append(prev[chain[-1]])
                    return chain[::-1]
                nxt.append(w)
        frontier = nxt
    return None


def _expression(expr: str) -> re.Pattern:
    """import-linter's module expressions: ``*`` one name, ``**`` one or more."""
    parts = [r"[^.]+(?:\.[^.]+)*" if p == "**" else (r"[^.]+" if p == "*" else re.escape(p))
             for p in expr.split(".")]
    return re.compile(r"\.".join(parts) + r"\Z")


def _matching(expr: str) -> set[str]:
    pattern = _expression(expr.strip())
    return {m for m in MODULES if pattern.match(m)}


def test_no_import_cycle_counting_every_import_statement():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles (each a set of modules that import each other):\n" + "\n".join(
        " <-> ".join(c) for c in cycles)


def test_the_scan_sees_every_form_of_import():
    """The scan the contracts rest on reads imports inside functions, resolves relative ones and
    sees literal dynamic imports (``synth.synthesis`` reaches the motion strategy only from inside
    ``synthesize``)."""
    assert "natsynth.synth.strategies.motion" in GRAPH["natsynth.synth.synthesis"]
    here = ("natsynth.validate.sweep", False)
    cases = {"import natsynth.synth.core.model": {"natsynth.synth.core.model"},
             "from ..synth.core import model": {"natsynth.synth.core.model"},
             "from .. import mjcf_export": {"natsynth.mjcf_export"},
             "def f():\n    from natsynth.synth import spec": {"natsynth.synth.spec"},
             "if TYPE_CHECKING:\n    from ..synth.core.problem import Problem": {"natsynth.synth.core.problem"},
             "import importlib\nimportlib.import_module('natsynth.synth.core.errors')": {"natsynth.synth.core.errors"},
             "__import__('natsynth.mjcf_export')": {"natsynth.mjcf_export"},
             "importlib.import_module('.curves', __package__)": {"natsynth.validate.curves"},
             "from . import curves\nimport numpy": {"natsynth.validate.curves"},
             "from natsynth.base.files import read_text": {"natsynth.base.files"}}
    for src, want in cases.items():
        assert _edges(*here, src) == want, src
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("contract", [c for c in CONTRACTS if c["type"] == "layers"], ids=lambda c: c["name"])
def test_layers_only_look_down(contract):
    for container in contract["containers"]:
        layers = [[f"{container}.{name.strip()}" for name in re.split(r"[|:]", layer)]
                  for layer in contract["layers"]]
        children = {m.split(".")[len(container.split("."))] for m in MODULES
                    if m.startswith(container + ".")}
        named = {m.rpartition(".")[2] for layer in layers for m in layer}
        assert children <= named, f"{container}: not in any layer: {sorted(children - named)}"
        for i, layer in enumerate(layers):
            own = {m for m in MODULES if any(_inside(m, p) for p in layer)}
            above = {m for higher in layers[:i] for p in higher for m in MODULES if _inside(m, p)}
            chain = _chain(GRAPH, own, above)
            assert chain is None, f"a lower layer imports a higher one: {' -> '.join(chain)}"
            if "|" in contract["layers"][i]:  # independent siblings
                for p in layer:
                    mine = {m for m in MODULES if _inside(m, p)}
                    others = {m for q in layer if q != p for m in MODULES if _inside(m, q)}
                    chain = _chain(GRAPH, mine, others)
                    assert chain is None, f"independent siblings import each other: {' -> '.join(chain)}"


@pytest.mark.parametrize("contract", [c for c in CONTRACTS if c["type"] == "forbidden"], ids=lambda c: c["name"])
def test_forbidden_imports(contract):
    forbidden = {m for f in contract["forbidden_modules"] for base in _matching(f) for m in MODULES
                 if _inside(m, base)}
    skip = set()
    for rule in contract.get("ignored_imports", []):
        a, b = (_matching(x) for x in rule.split("->"))
        skip |= {(x, y) for x in a for y in b}
    # edges a contract ignores do not count, in chains either (import-linter's rule)
    graph = {m: {w for w in ws if (m, w) not in skip} for m, ws in GRAPH.items()}
    for package in contract["source_modules"]:
        own = {m for m in MODULES if _inside(m, package)}  # a package never forbids itself
        chain = _chain(graph, own, forbidden - own)
        assert chain is None, f"{contract['name']}: {' -> '.join(chain)}"


def test_the_shared_base_is_standard_library_only():
    """natsynth.base sits below every library: it imports nothing of the project and nothing
    outside the standard library."""
    for m, (path, _) in MODULES.items():
        if not _inside(m, "natsynth.base"):
            continue
        assert not GRAPH[m] - {x for x in MODULES if _inside(x, "natsynth.base")}, m
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                tops = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level:
                tops = {node.module.split(".")[0]}
            else:
                continue
            assert tops <= set(sys.stdlib_module_names) | {"__future__"}, (m, tops)
