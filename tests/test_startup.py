"""What ``natsynth`` imports to start (issue 12: a plain ``synthesize`` must start fast).

Module sets, not times: a fresh interpreter runs the command and lists what it loaded. Timing is
benchmarks/startup.py's job.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from natsynth.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parent.parent

# run the command in a fresh interpreter, its report swallowed; print the exit code and sys.modules
PROBE = """
import contextlib, io, json, sys
import natsynth.cli
with contextlib.redirect_stdout(io.StringIO()):
    code = natsynth.cli.main({argv!r})
print(json.dumps({{"code": code, "modules": sorted(sys.modules)}}))
"""


def _loaded(argv: list[str]) -> tuple[int, set[str]]:
    p = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv)], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout.strip().splitlines()[-1])
    return d["code"], set(d["modules"])


def _heavy(modules: set[str]) -> list[str]:
    # numpy.ma / numpy.random: ~30 ms each, pulled in by np.unique without return arrays and by
    # np.random in a compile; neither is needed to synthesise
    return sorted(m for m in modules if m.split(".")[0] in {"mujoco", "matplotlib", "scipy"}
                  or m in {"numpy.ma", "numpy.random"}
                  or m.startswith(("natsynth.synth.homotopy", "natsynth.pipeline", "natsynth.figures",
                                   "natsynth.checks")))


def test_synthesize_loads_nothing_heavy():
    code, mods = _loaded(["synthesize", str(ROOT / "examples" / "fourbar_path.toml")])
    assert code == 0
    assert "natsynth.synth.solvers.front" in mods  # it did synthesise (the empty list below is not from an early exit)
    assert _heavy(mods) == []
    # the other commands' modules wait for their command
    assert not mods & {"natsynth.analyze", "natsynth.homotopy_cmd", "natsynth.explore.cli", "natsynth.commands"}


def test_synthesize_with_an_output_loads_nothing_heavy_for_its_provenance(tmp_path):
    """``-o`` writes the provenance (scipy, mujoco, matplotlib versions): read from the installed
    metadata, not by importing them."""
    out = tmp_path / "r.json"
    code, mods = _loaded(["synthesize", str(ROOT / "examples" / "fourbar_path.toml"), "-o", str(out)])
    assert code == 0 and _heavy(mods) == []
    assert json.loads(out.read_text())["provenance"]["scipy"]


def test_motion_synthesis_needs_no_scipy():
    """The motion strategy (the README's main job) solves its poses and design steps with numpy
    alone: scipy.sparse / scipy.optimize cost ~0.8 s of a `natsynth run` when they were imported
    for a CSR pattern and a bounded step whose bounds were not reached."""
    code, mods = _loaded(["synthesize", str(ROOT / "examples" / "five_link_motion.toml")])
    assert code == 0
    assert "natsynth.synth.solvers.motion" in mods
    assert _heavy(mods) == []


def test_help_lists_every_command(capsys):
    """The top-level parser still has every command (a named command imports only its own module)."""
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for cmd in ["synthesize", *COMMANDS]:
        assert cmd in out


def test_commands_table_names_the_module_of_each_command():
    """COMMANDS is right and complete: each module registers exactly the commands the table gives
    it (a wrong entry would cost the full import, a missing one a command that only --help finds)."""
    import argparse
    import importlib

    for name in set(COMMANDS.values()):
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(f"natsynth.{name}").register(sub)
        assert sorted(sub.choices) == sorted(c for c, m in COMMANDS.items() if m == name)


@pytest.mark.parametrize("cmd", ["export", "run", "homotopy"])
def test_a_command_parses_with_its_module_alone(cmd, capsys):
    assert main([cmd, "--help"]) == 0
    assert f"usage: natsynth {cmd}" in capsys.readouterr().out


def test_run_loads_only_its_own_commands():
    """``natsynth run`` with a usage error: the parser of ``run`` only, not the homotopy or
    explore modules."""
    code, mods = _loaded(["run", str(ROOT / "examples" / "fourbar_path.toml")])  # no --out: exit 2
    assert code == 2
    assert "natsynth.pipeline" in mods
    assert not mods & {"natsynth.analyze", "natsynth.homotopy_cmd", "natsynth.explore.cli", "natsynth.synth.homotopy"}


def test_unknown_command_lists_every_command(capsys):
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    for cmd in ["synthesize", *COMMANDS]:
        assert cmd in err


def test_synth_package_names_resolve_lazily():
    """``import natsynth.synth`` leaves the spec loader and the kinematic analysis for first use (PEP 562),
    and the public names are still the real objects."""
    probe = ("import sys; from natsynth import synth; "
             "before = {'natsynth.synth.spec.load', 'natsynth.synth.analysis.kinematics'} & set(sys.modules); "
             "from natsynth.synth import Analysis, load_spec, solve; "
             "import natsynth.synth.analysis.kinematics as k, natsynth.synth.synthesis as s; "
             "print(sorted(before), Analysis is k.Analysis, load_spec is s.load_spec, callable(solve), "
             "'Drive' in dir(synth))")
    p = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.stdout.split() == ["[]", "True", "True", "True", "True"], p.stderr
