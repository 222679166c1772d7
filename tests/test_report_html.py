"""report.html (issue 27): verdict first, every check, every figure embedded, spec text escaped,
nothing fetched; rendered in headless Chromium (Debian's ``chromium``; `.ci/run` installs it and
sets NATSYNTH_REQUIRE_CHROMIUM=1, so there the render test cannot skip)."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from PIL import Image

from natsynth import report_html
from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("NATSYNTH_REQUIRE_CHROMIUM") == "1":
            pytest.fail("NATSYNTH_REQUIRE_CHROMIUM=1 but no chromium on PATH")
        pytest.skip("no headless Chromium here (Debian: apt-get install chromium)")
    return exe


FIGURES: dict[str, dict] = {}


@pytest.fixture(scope="module")
def fourbar_run(tmp_path_factory):
    """``natsynth run examples/fourbar_path.toml``, each figure's legend and annotations kept."""
    from natsynth import plots

    save = plots._save

    def keep(fig, path):
        ax = fig.axes[0]
        FIGURES[Path(path).name] = {
            "lines": {ln.get_label(): ln.get_color() for ln in ax.get_lines()},
            "texts": [t.get_text() for t in ax.texts]}
        save(fig, path)

    out = tmp_path_factory.mktemp("run") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plots, "_save", keep)
        mp.setenv("NATSYNTH_FIGURES", "inline")  # the figures are inspected here, not in a worker
        rc = main(["run", str(EX / "fourbar_path.toml"), "--out", str(out), "--steps", "73"])
    assert rc == 1     # the paper design's branch defect
    return out


def test_coupler_path_shows_the_branches_and_labels_the_limit_positions(fourbar_run):
    fig = FIGURES["coupler_path.png"]
    lines = fig["lines"]
    assert lines["solver, branch 0"] != lines["solver, branch 1"]      # two branches, two colours
    # the closed form's limits of the paper design: 38.259889 and 72.210733 deg (README)
    assert "limit 38.26°" in fig["texts"] and "limit 72.21°" in fig["texts"]
    assert "P5 (branch 1)" in fig["texts"] and "P4 (branch 0)" in fig["texts"]


def _images(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/(?:png|gif);base64,([A-Za-z0-9+/=]+)"', text)]


def test_report_is_self_contained_with_the_verdict_first(fourbar_run):
    text = (fourbar_run / "report.html").read_text()
    v = json.loads((fourbar_run / "validation.json").read_text())
    body = text[text.index("<body>"):]
    assert body.index('id="verdict"') < body.index("<h2>Checks</h2>") < body.index("<h2>Figures</h2>")
    assert re.search(r'class="verdict fail" id="verdict">FAIL<span class="why">branches: precision points '
                     r"on one branch.*branch defect; P4→P5 passes limit position\(s\) at 72\.2107", text)
    assert text.count("<tr class=") == len(v["checks"])          # one row per check line
    for im in _images(text):                                     # every figure a whole PNG
        Image.open(io.BytesIO(im)).verify()
    assert len(_images(text)) == 2                 # fourbar_path: the coupler-path figure and the motion
    assert not re.search(r'(src|href)="(?!data:)', text) and "<script" not in text
    assert v["provenance"]["spec_sha256"] in text and "L1A" in text


def test_spec_text_is_escaped(tmp_path):
    checks = [{"group": "<b>g</b>", "name": "<script>alert(1)</script>", "value": 1.0, "tolerance": 0.0,
               "unit": "&", "ok": False, "requirement": True, "detail": '"quoted" <i>'}]
    report_html.write(tmp_path, "<img src=x onerror=alert(1)>", checks, {"natsynth": "x"}, [], [])
    text = (tmp_path / "report.html").read_text()
    assert "<script>" not in text and "<img src=x" not in text and "<b>g</b>" not in text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text and "&quot;quoted&quot; &lt;i&gt;" in text


def test_a_changed_design_is_shown_as_checked_beside_the_synthesised(tmp_path):
    """A what-if (--perturb) or --jitter run: the checks judged another design than result.json's;
    the design table shows both, the checked one first, in the spec's units."""
    result = {"design": {"a": 420.0, "b": 100.0}, "design_initial": {"a": 400.0, "b": 90.0},
              "units": {"design": {"a": "mm", "b": "mm"}}, "held": ["b"]}
    validation = {"checks": [{"group": "g", "name": "n", "value": 0.0, "tolerance": 0.0, "unit": "", "ok": True}]}
    report_html.write_run(tmp_path, "m", validation, result, checked={"a": 421.0, "b": 100.0})
    text = (tmp_path / "report.html").read_text()
    assert "<h2>Design (changed after synthesis: every check judges the &#x27;checked&#x27; column)</h2>" in text
    rows = re.findall(r"<tr>(.*?)</tr>", text)
    cells = [re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r) for r in rows]
    assert ["design variable", "checked", "synthesised (result.json)", "unit", "initial", ""] in cells
    assert ["a", "421", "420", "mm", "400", ""] in cells and ["b", "100", "100", "mm", "90", "held"] in cells
    report_html.write_run(tmp_path, "m", validation, result)              # a plain run: one value column
    text = (tmp_path / "report.html").read_text()
    assert "<h2>Design</h2>" in text and ["a", "420", "mm", "400", ""] in [
        re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r) for r in re.findall(r"<tr>(.*?)</tr>", text)]


def test_verdict_sentence():
    ok = [{"group": "a", "name": "x", "ok": True}, {"group": "t", "name": "r", "ok": True, "requirement": False}]
    assert report_html.verdict_sentence(ok) == "Every requirement was checked and met (1 checks)."
    bad = ok + [{"group": "b", "name": "y", "ok": False, "detail": "why"}, {"group": "c", "name": "z", "ok": False}]
    assert report_html.verdict_sentence(bad) == "b: y failed: why (1 more failed)."


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_chromium_renders_the_verdict_above_the_fold_and_every_image(fourbar_run, tmp_path):
    exe = _chromium()
    page = fourbar_run / "report.html"
    shot = tmp_path / "shot.png"
    subprocess.run([exe, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
                    "--window-size=1280,800", page.as_uri()], check=True, capture_output=True, timeout=120)
    img = Image.open(shot).convert("RGB")
    top = img.crop((0, 0, img.width, 200))
    # the FAIL banner's background (#fde7e7) and its red edge (#c5221f) are in the first 200 px
    colours = {c for _, c in top.getcolors(1 << 20)}
    assert (0xFD, 0xE7, 0xE7) in colours and (0xC5, 0x22, 0x1F) in colours
    # every image decoded by the browser: a copy of the page with a probe that writes each
    # image's natural width into the DOM, dumped after load
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace(
        "</body>", "<script>onload=()=>document.body.dataset.widths=[...document.images]"
                   ".map(i=>i.complete?i.naturalWidth:0).join(',')</script></body>"))
    dom = subprocess.run([exe, *FLAGS, f"--user-data-dir={tmp_path / 'profile2'}", "--dump-dom",
                          "--virtual-time-budget=5000", probe.as_uri()], check=True, capture_output=True,
                         text=True, timeout=120).stdout
    widths = [int(w) for w in re.search(r'data-widths="([0-9,]*)"', dom).group(1).split(",") if w]
    assert widths and all(w > 100 for w in widths), widths


def _keyframe_sites(model_xml: Path) -> dict[str, dict[str, object]]:
    """Every keyframe of ``model_xml``, loaded by MuJoCo: {key: {site: world position}}."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(model_xml))
    d = mujoco.MjData(m)
    out = {}
    for k in range(m.nkey):
        mujoco.mj_resetDataKeyframe(m, d, k)
        mujoco.mj_forward(m, d)
        out[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, k)] = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i): d.site_xpos[i].copy() for i in range(m.nsite)}
    return out


def assert_keyframes_are_the_precision_points(folder: Path, scale: float = 1.0) -> None:
    """One keyframe per precision point; in each, every site (loop copies ``P:B`` included) where
    result.json puts its point, to 1e-9 of the mechanism's size (``scale``: result.json's length
    unit in metres)."""
    import numpy as np

    res = json.loads((folder / "result.json").read_text())
    keys = _keyframe_sites(folder / "model.xml")
    assert sorted(keys) == sorted(f"P{pp}" for pp in res["coordinates"])
    for pp, coords in res["coordinates"].items():
        pts = np.array([c for c in coords.values()]) * scale
        size = float(np.ptp(pts, axis=0).max())
        sites = keys[f"P{pp}"]
        checked = 0
        for site, xyz in sites.items():
            point = site.split(":", 1)[0]
            if point in coords:
                want = np.pad(np.asarray(coords[point], float) * scale, (0, 3 - len(coords[point])))
                assert np.abs(xyz - want).max() <= 1e-9 * size, (pp, site, xyz, want)
                checked += 1
        assert checked >= 3


def test_model_has_a_keyframe_per_precision_point(fourbar_run):
    # MuJoCo loads the MJCF and, at each keyframe, puts every site on the solver's configuration
    assert_keyframes_are_the_precision_points(fourbar_run)


def test_motion_gif_shows_the_mujoco_sweep(fourbar_run):
    im = Image.open(fourbar_run / "motion.gif")
    stations = len((fourbar_run / "curves_mujoco.csv").read_text().splitlines()) - 1
    from natsynth.animation import MAX_FRAMES, SIZE

    assert im.n_frames == min(stations, MAX_FRAMES) and im.size == SIZE
    # every frame differs from the next: the mechanism moves
    frames = []
    for k in (0, im.n_frames // 2, im.n_frames - 1):
        im.seek(k)
        frames.append(im.convert("RGB").tobytes())
    assert len(set(frames)) == 3
