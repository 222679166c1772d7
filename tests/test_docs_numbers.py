"""The docs cannot go stale: every marked number of README.md and docs/*.md equals a fresh run of
the generator that writes it (``python -m benchmarks.docs``), every relative link stays inside the
repository, and every Python sample compiles and imports what it names."""

import ast
import re
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:      # benchmarks/ is not installed: a bare `pytest` run from elsewhere
    sys.path.insert(0, str(ROOT))
from benchmarks import docs  # noqa: E402

FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _compare(tier: str) -> list[str]:
    names = docs.selection(None, tier)
    texts = {str(p.relative_to(ROOT)): p.read_text() for p in docs.doc_files()}
    with tempfile.TemporaryDirectory(prefix="natsynth-docs-test-") as tmp:
        values = docs.collect(names, docs.Context(Path(tmp)), log=lambda *_: None)
    problems = docs.orphans(texts, values, names)
    for where, text in texts.items():
        problems += docs.stale(text, values, f"{where}: ")
    return problems


def test_fast_numbers_are_fresh():
    """Syntheses and solver-side analyses (a few seconds): `python -m benchmarks.docs` rewrites any
    number listed here."""
    assert _compare("fast") == []


def test_committed_numbers_match_their_records():
    """Homotopy and atlas counts and every timing equal the committed records under benchmarks/."""
    assert _compare("committed") == []


@pytest.mark.slow
def test_slow_numbers_are_fresh():
    """natsynth run / analyze / tune in MuJoCo, the Monte-Carlo bands, the Burmester homotopy
    (about a minute and a half)."""
    assert _compare("slow") == []


def test_every_marker_is_generated():
    """No marked key without a generator (a typo would otherwise never be checked)."""
    keys = {k for p in docs.doc_files() for k, _ in docs.markers(p.read_text())}
    assert keys, "no marked numbers at all"
    assert sorted(k for k in keys if k.split(".")[0] not in docs.GENERATORS) == []


def test_rewrite_round_trip():
    text = "a <!-- num:x.y -->1.0<!-- /num --> b\n<!-- table:x.t -->\n| 1 |\n<!-- /table -->\n"
    new = docs.rewrite(text, {"x.y": "2.0", "x.t": "| 2 |"})
    assert new == "a <!-- num:x.y -->2.0<!-- /num --> b\n<!-- table:x.t -->\n| 2 |\n<!-- /table -->\n"
    assert docs.stale(new, {"x.y": "2.0", "x.t": "| 2 |"}) == []
    assert docs.stale(text, {"x.y": docs.mag(3e-28)}) != []
    assert docs.stale("<!-- num:x.y -->1e-28<!-- /num -->", {"x.y": docs.mag(3e-28)}) == []
    assert docs.up1(8.26e-10) == "9e-10" and docs.up1(9.5e-3) == "1e-2"


def test_links_stay_inside_the_repository():
    """A relative link or image of a doc resolves to a file of this checkout (no ../shared/…)."""
    bad = []
    for p in docs.doc_files():
        text = p.read_text()
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            f = (p.parent / target.split("#")[0]).resolve()
            if not f.is_relative_to(ROOT) or not f.exists():
                bad.append(f"{p.name}: {target}")
        bad += [f"{p.name}: `{m}`" for m in re.findall(r"`(\.\./[^`]*)`", text)]
    assert bad == []


def _python_blocks():
    return [(p.relative_to(ROOT), i, b) for p in docs.doc_files() for i, b in enumerate(FENCE.findall(p.read_text()))]


@pytest.mark.parametrize("where,i,block", _python_blocks(), ids=lambda x: str(x) if isinstance(x, (Path, int)) else "")
def test_python_samples_import(where, i, block):
    """Every ```python block compiles and every name it imports exists (the import names are
    natsynth.synth, natsynth.validate, natsynth.mjcf_export)."""
    tree = ast.parse(block, f"{where} block {i}")
    import importlib.util

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                importlib.import_module(a.name)
        elif isinstance(node, ast.ImportFrom):
            mod = importlib.import_module(node.module)
            for a in node.names:
                assert hasattr(mod, a.name) or importlib.util.find_spec(f"{node.module}.{a.name}"), \
                    f"{where}: from {node.module} import {a.name}"


def test_readme_example_1_runs():
    """README's Python sample (Example 1 built in code) runs and solves."""
    block = next(b for p, _, b in _python_blocks() if p.name == "README.md" and "Model(" in b)
    ns: dict = {}
    exec(compile(block.replace("print(", "(lambda *a: None)("), "README.md", "exec"), ns)
    assert ns["r"].outcome == "solved"


def test_mjcf_conventions_samples_run():
    """docs/mjcf_conventions.md's two samples (set the drive, read the metadata) run on an
    exported model as written."""
    import mujoco
    from natsynth.mjcf_export import export_mjcf
    from natsynth.synth.synthesis import load_spec, synthesize

    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    r = synthesize(model)
    xml = export_mjcf(model, r.design, r.coordinates["1"], drive_range=(0.7, 1.2))
    blocks = [b for p, _, b in _python_blocks() if p.name == "mjcf_conventions.md"]
    assert len(blocks) == 2
    ns = {"mujoco": mujoco, "m": mujoco.MjModel.from_xml_string(xml), "v": 0.8}
    for b in blocks:
        exec(compile(b, "docs/mjcf_conventions.md", "exec"), ns)
    assert ns["text"](ns["m"], "natsynth:format") == "natsynth-mjcf 1"
