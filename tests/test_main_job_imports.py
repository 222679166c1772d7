"""The main job's floor (issue 28, item 3): what ``natsynth run`` no longer loads in its own process,
and that the cheaper ways give the very same bytes (benchmarks/main_job.py measures the time).

* ``MUJOCO_GL=disable`` (natsynth.cli, unless the user set it): ``import mujoco`` then skips its
  GLFW context, whose library search starts a Python subprocess per candidate;
* keyframe names quoted without ``xml.sax.saxutils`` (which imports urllib.request, http.client, ssl);
* sweep stations and GIF frames de-duplicated without ``np.unique`` (which imports numpy.ma);
* the provenance's versions read once MuJoCo (which the run sweeps in) is loaded: it imports the
  metadata reader itself, so the figure worker no longer imports and reads it first;
* the worker forked by os.fork, not multiprocessing (socket, its reducers: ~25 ms before the fork),
  and validate's golden-file comparison (validate.regression) loaded only when used.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the run's process must not load these (the worker may: matplotlib imports what it likes)
NOT_IN_THE_RUN = ("glfw", "mujoco.glfw", "xml.sax.saxutils", "urllib.request", "http.client", "ssl", "numpy.ma",
                  "matplotlib", "multiprocessing", "natsynth.validate.regression",
                  # Pillow's other file formats: the GIF is saved by its extension (natsynth.animation.gif_bytes)
                  "PIL.PngImagePlugin", "PIL.JpegImagePlugin", "PIL.BmpImagePlugin", "PIL.PpmImagePlugin")

PROBE = """
import json, sys
from natsynth.cli import main
code = main({argv!r})
print(json.dumps({{"code": code, "modules": sorted(sys.modules), "gl": __import__("os").environ.get("MUJOCO_GL")}}))
"""


def _probe(argv: list[str], **env: str) -> dict:
    e = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "NATSYNTH_FIGURES")}
    e.update(MPLBACKEND="Agg", **env)
    p = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, env=e)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_the_run_process_loads_no_gl_urllib_or_matplotlib(tmp_path):
    """The figures are drawn in the worker (forked: it has its own sys.modules), the GIF here with
    Pillow; MuJoCo's GL context and the XML quoting's urllib are not loaded. (numpy.ma is: this
    example's fused kernel calls np.unique, synth/core/fused.py; the main job's is checked below.)"""
    d = _probe(["run", str(ROOT / "examples" / "wiper_linkage1.toml"), "--out", str(tmp_path / "o"), "--steps", "37"],
               NATSYNTH_FIGURES="worker")
    assert d["code"] == 0 and d["gl"] == "disable"
    mods = set(d["modules"])
    assert "mujoco" in mods and "PIL.Image" in mods  # it did sweep in MuJoCo and draw the GIF here
    assert sorted(m for m in NOT_IN_THE_RUN if m in mods and m != "numpy.ma") == []
    assert (tmp_path / "o" / "motion.gif").stat().st_size > 0 and (tmp_path / "o" / "output_angles.png").exists()


@pytest.mark.slow  # a whole run of the main job (~2 s); the wiper run above is the default suite's
def test_the_main_job_process_loads_none_of_them(tmp_path):
    d = _probe(["run", str(ROOT / "examples" / "five_link_motion.toml"), "--out", str(tmp_path / "o")],
               NATSYNTH_FIGURES="worker")
    assert d["code"] == 0
    assert sorted(m for m in NOT_IN_THE_RUN if m in set(d["modules"])) == []
    assert (tmp_path / "o" / "motion.gif").exists() and (tmp_path / "o" / "suspension_curves.png").exists()


def test_the_gif_saved_by_its_extension_is_the_gif_pillow_writes_by_format_name():
    """gif_bytes (the format from the name's extension: Pillow loads only its GIF plugin) against
    Pillow's save with format="GIF" (the reference: every common plugin loaded first), byte for
    byte, on paletted frames that differ, repeat and stand alone."""
    import io

    from PIL import Image, ImageDraw

    from natsynth.animation import gif_bytes

    rng = random.Random(36)
    for count in (1, 2, 7):
        frames = []
        for k in range(count):
            im = Image.new("P", (64, 48), 0)
            im.putpalette([255, 255, 255, 0, 0, 0, 31, 119, 180])
            ImageDraw.Draw(im).line([(rng.randint(0, 63), rng.randint(0, 47)) for _ in range(3)], fill=2, width=3)
            frames.append(im if k != 3 else frames[-1].copy())
        ref = io.BytesIO()
        frames[0].save(ref, format="GIF", save_all=True, append_images=frames[1:], duration=80, loop=0,
                       optimize=False)
        assert gif_bytes(frames) == ref.getvalue(), count


def test_a_users_mujoco_gl_is_kept():
    p = subprocess.run([sys.executable, "-c", "import os, natsynth.cli; print(os.environ['MUJOCO_GL'])"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60, env={**os.environ, "MUJOCO_GL": "egl"})
    assert p.stdout.strip() == "egl", p.stderr


def test_keyframe_names_are_quoted_exactly_as_the_standard_library_quotes_them():
    """The reference is xml.sax.saxutils.quoteattr itself, on every special character and on
    random names made of them (both quote kinds, entities, controls, non-ASCII)."""
    from natsynth.validate.keyframes import _quoteattr

    alphabet = list("&<>\"'\n\r\t aZ9_-é€\u202e;%")
    rng = random.Random(28)
    names = ["P1", "", "a\"b", "a'b", "a\"b'c", "&amp;", "<key>", *alphabet]
    names += ["".join(rng.choice(alphabet) for _ in range(rng.randint(1, 12))) for _ in range(2000)]
    for n in names:
        assert _quoteattr(n) == quoteattr(n), repr(n)


def test_sweep_stations_are_what_np_unique_gives():
    """with_precision_points' stations are np.unique's (the reference), precision values inserted
    on, between and beside the grid, -0.0 and 0.0 among them."""
    from natsynth.synth.core.batch import sorted_unique

    rng = np.random.default_rng(3)
    for _ in range(200):
        grid = np.linspace(-0.1, 0.1, int(rng.integers(2, 50)))
        extra = np.concatenate([rng.choice(grid, 3), rng.uniform(-0.1, 0.1, 2), [0.0, -0.0]])
        a = np.concatenate([grid, extra])
        u = sorted_unique(a)
        assert u.tobytes() == np.unique(a).tobytes()
        k = np.linspace(0, 200, 60).round().astype(int)
        assert np.array_equal(sorted_unique(k), np.unique(k))


def test_the_runs_provenance_is_read_in_its_own_process_once_mujoco_is_loaded(tmp_path):
    """The provenance is read in the run's own process after MuJoCo (which it sweeps in) is
    loaded, nothing by the worker: every version is the reference's (this process's numpy, the
    installed metadata of the others), in result.json and validation.json alike, and the run
    process had MuJoCo loaded and its metadata reader with it."""
    from importlib.metadata import version

    out = tmp_path / "o"
    d = _probe(["run", str(ROOT / "examples" / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"],
               NATSYNTH_FIGURES="worker")
    assert d["code"] == 0 and {"mujoco", "importlib.metadata"} <= set(d["modules"])
    prov = json.loads((out / "result.json").read_text())["provenance"]
    assert prov["numpy"] == np.__version__
    others = ("scipy", "mujoco", "matplotlib")
    assert [prov[n] for n in others] == [version(n) for n in others]
    assert json.loads((out / "validation.json").read_text())["provenance"] == prov


EXIT_PROBE = """
import atexit, os, sys
marker = sys.argv[1]
atexit.register(lambda: open(marker, "w").write("the interpreter's shutdown ran"))
sys.argv[1:] = sys.argv[2:]
from natsynth.cli import console
console()
"""


@pytest.mark.parametrize("argv, code, fast", [(["--version"], 0, True),
                                             (["run", "no_such_spec.toml", "--out", "o"], 2, True),
                                             (["explore", "no_such_spec.toml", "--out", "o"], 2, False)])
def test_the_console_script_exits_with_the_status_and_every_line_without_the_teardown(argv, code, fast, tmp_path):
    """console() = main(), stdout and stderr flushed, then for run/check/synthesize os._exit: a pipe
    gets every line and the status is main()'s, while the interpreter's shutdown (atexit here)
    never runs; any other command (explore: a Dask cluster) ends through the shutdown as before."""
    marker = tmp_path / "shutdown"
    p = subprocess.run([sys.executable, "-c", EXIT_PROBE, str(marker), *argv], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120, env={**os.environ, "NATSYNTH_FIGURES": "inline"})
    assert p.returncode == code and marker.exists() != fast, p.stderr[-500:]
    if code == 0:
        assert p.stdout.startswith("natsynth ") and p.stderr == ""
    else:
        assert p.stdout == "" and len(p.stderr.strip().splitlines()) == 1 and "no_such_spec.toml" in p.stderr
