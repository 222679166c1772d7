"""docs/tutorial.md, run as a new user would (issue 27 item 6): every ``$ natsynth`` command of
the page, in a folder holding the page's spec and a copy of the bundled examples; each verdict the
page states (its ``<!-- expect: ... -->`` line) is checked, and step 1's design is compared with
Freudenstein's closed form for the page's three pairs."""

from __future__ import annotations

import io
import json
import re
import shlex
import shutil
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from natsynth.cli import main

ROOT = Path(__file__).resolve().parent.parent
PAGE = (ROOT / "docs" / "tutorial.md").read_text()
STEPS = re.findall(r"```console\n\$ (natsynth [^\n]*)\n```\n<!-- expect: ([^\n]*) -->", PAGE)


def _expectations(text: str) -> tuple[int, list[str]]:
    return int(re.match(r"exit (\d);", text).group(1)), re.findall(r'"([^"]*)"', text)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("tutorial")
    spec = re.search(r"```toml\n(.*?)```", PAGE, re.S).group(1)
    (d / "first_fourbar.toml").write_text(spec)
    shutil.copytree(ROOT / "examples", d / "examples")
    return d


def test_the_page_has_its_steps():
    assert [s.split()[1] for s, _ in STEPS] == ["run", "run", "run", "check"]


# step 1 in the default run; the bundled examples' steps (the same runs as the verdict table's) slow
@pytest.mark.parametrize("command, expect", [
    pytest.param(c, e, id=c.split()[2], marks=[] if i == 0 else [pytest.mark.slow]) for i, (c, e) in enumerate(STEPS)])
def test_step(folder, command, expect, monkeypatch):
    code, phrases = _expectations(expect)
    monkeypatch.chdir(folder)
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(shlex.split(command)[1:])
    out = buf.getvalue()
    assert rc == code, out[-3000:]
    for p in phrases:
        assert p in out, (p, out[-3000:])


def freudenstein(theta_deg, phi_deg, d: float) -> tuple[float, float, float]:
    """(crank, coupler, rocker) through three (crank, rocker) angle pairs, ground d: the linear
    solve of K1 cos(phi) - K2 cos(theta) + K3 = cos(theta - phi), K1 = d/a, K2 = d/c,
    K3 = (a^2 - b^2 + c^2 + d^2) / (2 a c)."""
    th, ph = np.radians(theta_deg), np.radians(phi_deg)
    K = np.linalg.solve(np.stack([np.cos(ph), -np.cos(th), np.ones(3)], 1), np.cos(th - ph))
    a, c = d / K[0], d / K[1]
    return a, float(np.sqrt(a * a + c * c + d * d - 2 * a * c * K[2])), c


def test_step_1_design_is_freudensteins(folder):
    if not (folder / "out" / "first" / "result.json").exists():
        pytest.skip("step 1 did not run")
    res = json.loads((folder / "out" / "first" / "result.json").read_text())
    spec = (folder / "first_fourbar.toml").read_text()
    angles = [json.loads("{" + re.sub(r'("\d") =', r"\1:", m) + "}")
              for m in re.findall(r"angle_deg = \{ (.*?) \}", spec)]
    th, ph = ([v for _, v in sorted(a.items())] for a in angles)
    a, b, c = freudenstein(th, ph, 1000.0)
    # the synthesis' acceptance is 1e-8 x the size (1420 mm) on every row: lengths to ~1e-5 mm
    assert res["design"]["crank"] == pytest.approx(a, abs=1e-5)
    assert res["design"]["coupler"] == pytest.approx(b, abs=1e-5)
    assert res["design"]["rocker"] == pytest.approx(c, abs=1e-5)
    # the page's numbers are these, rounded
    for name, v in (("crank", a), ("coupler", b), ("rocker", c)):
        assert f"{name} {v:.3f} mm" in PAGE
