"""natsynth as an installed package: one import namespace, every package found, the examples and
the version reachable from the command line. (.ci/run builds the wheel and proves the same on an
install outside the checkout; these tests keep the checkout's side of it honest.)"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

import natsynth
from natsynth.cli import main
from natsynth.errors import CLIError

ROOT = Path(__file__).resolve().parents[1]
LIBRARIES = {"synth": "natsynth.synth", "mjcf_export": "natsynth.mjcf_export", "validate": "natsynth.validate",
             "natsynth": "natsynth"}


def _setup_module():
    spec = importlib.util.spec_from_file_location("natsynth_setup", ROOT / "setup.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # not __main__: setup() does not run
    return mod


def _package_folders() -> dict[str, Path]:
    """Every folder with an __init__.py under the four roots, by its installed name."""
    out = {}
    for folder, name in LIBRARIES.items():
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            rel = init.parent.relative_to(ROOT / folder).parts
            out[".".join((name, *rel))] = init.parent
    return out


def test_setup_finds_every_package_under_the_namespace():
    """A hand list once left synth.spec.joints out of every wheel: the list comes from the tree now."""
    packages = set(_setup_module()._packages())
    assert packages == set(_package_folders()), "setup.py and the tree disagree"
    assert all(p == "natsynth" or p.startswith("natsynth.") for p in packages)
    assert "natsynth.synth.spec.joints" in packages


def test_data_folders_inside_the_libraries_ship_as_packages():
    """A folder without __init__ (data only) is listed by name: setuptools warned that one it
    reached only through a parent's package_data glob 'would be ignored' in a later version."""
    setup = _setup_module()
    data = set(setup._data_packages())
    folders = {".".join((name, *d.relative_to(ROOT / folder).parts))
               for folder, name in LIBRARIES.items() for d in (ROOT / folder).rglob("*")
               if d.is_dir() and d.name != "__pycache__" and "__pycache__" not in d.parts
               and not (d / "__init__.py").exists()}
    assert data == folders and "natsynth.synth.homotopy.data" in data
    assert any((ROOT / "synth" / "homotopy" / "data").glob("*.npz"))


def test_the_examples_ship_as_package_data():
    setup = _setup_module()
    examples = setup._example_packages()
    assert examples[0] == "natsynth.examples" and "natsynth.examples.suspensions" in examples
    shipped = {p.relative_to(ROOT / "examples").as_posix() for p in (ROOT / "examples").rglob("*.toml")}
    assert shipped and all(p.count("/") <= 1 for p in shipped)  # the globs "*.toml" per package reach them


def _optional_libraries() -> set[str]:
    """Top-level import names of pyproject's optional extras (not the test tools): a module that
    needs one may be absent from an install without it (numba -> numba; bertini2 -> bertini2)."""
    import re
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    return {re.split(r"[<>=!\[ ;]", req, maxsplit=1)[0].replace("-", "_")
            for extra, reqs in extras.items() if extra != "test" for req in reqs}


def test_every_module_imports_under_its_namespaced_name():
    names = []
    for name, folder in _package_folders().items():
        names += [name] + [f"{name}.{f.stem}" for f in sorted(folder.glob("*.py")) if f.stem != "__init__"]
    names = [n for n in names if not n.endswith("__main__")]
    optional = _optional_libraries()
    for n in names:
        try:
            importlib.import_module(n)
        except ModuleNotFoundError as e:   # only an optional extra's library may be missing
            if (e.name or "").split(".")[0] not in optional:
                raise
    assert len(names) > 100


def test_no_module_imports_the_bare_library_names():
    """`import synth` / `from validate import …` would import another distribution's module (configobj
    installs a top-level `validate`) or nothing at all from a wheel."""
    bad = []
    for f in sorted(ROOT.rglob("*.py")):
        if {".venv", "build", ".ci"} & set(f.relative_to(ROOT).parts):  # .ci imports configobj's validate
            continue
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
            bad += [f"{f.relative_to(ROOT)}:{node.lineno}: {m}" for m in mods
                    if m.split(".")[0] in ("synth", "mjcf_export", "validate")]
    assert not bad


def test_version_from_the_command_line_and_python_m(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"natsynth {natsynth.__version__}"
    p = subprocess.run([sys.executable, "-m", "natsynth", "--version"], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert (p.returncode, p.stdout.strip()) == (0, f"natsynth {natsynth.__version__}")


def test_examples_lists_and_copies_without_overwriting(tmp_path, capsys):
    assert main(["examples"]) == 0
    out = capsys.readouterr().out
    assert "five_link_motion.toml" in out and "suspensions/double_wishbone.toml" in out
    assert main(["examples", "--copy", str(tmp_path / "ex")]) == 0
    copied = sorted(p.relative_to(tmp_path / "ex").as_posix() for p in (tmp_path / "ex").rglob("*.toml"))
    assert copied == sorted(p.relative_to(ROOT / "examples").as_posix() for p in (ROOT / "examples").rglob("*.toml"))
    (tmp_path / "ex" / "wiper_linkage1.toml").write_text("# mine\n")
    capsys.readouterr()
    assert main(["examples", "--copy", str(tmp_path / "ex")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists" in err[0] and "nothing was copied" in err[0]
    assert (tmp_path / "ex" / "wiper_linkage1.toml").read_text() == "# mine\n"


def test_a_copied_two_stage_example_still_finds_its_first_stage(tmp_path):
    """wiper_linkage2 takes its crank `from = "wiper_linkage1.toml"`: the copy keeps them side by side."""
    assert main(["examples", "--copy", str(tmp_path)]) == 0
    assert main(["synthesize", str(tmp_path / "wiper_linkage2.toml")]) == 0


def test_output_sets_refuse_a_non_posix_system_in_one_line():
    from natsynth.outputset import require_posix

    require_posix("out")  # this machine
    with pytest.raises(CLIError) as e:
        require_posix("out", platform="nt")
    assert str(e.value).count("\n") == 0 and "POSIX" in str(e.value) and e.value.code == 2
