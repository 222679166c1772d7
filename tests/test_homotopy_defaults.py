"""explore's defaults (issue 26): the certified homotopy for a spec of a known family, otherwise
the multi-start with independent poses; the family matcher's reach; rigid starts' geometry."""

import argparse
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.homotopy.families import family_of
from natsynth.synth.synthesis import load_spec

from natsynth.cli import main
from natsynth.explore.cli import _auto_method
from natsynth.explore.starts import sobol_starts, start_box, start_model

EX = Path(__file__).resolve().parents[1] / "examples"


def _args(**kw):
    return argparse.Namespace(**{"scheduler": None, **kw})


@pytest.mark.parametrize("spec, family", [("fourbar_path.toml", True), ("fourbar_path_check.toml", False),
                                          ("fourbar_path_free_pivots.toml", False),
                                          ("fourbar_guidance.toml", False), ("wiper_linkage1.toml", False)])
def test_auto_picks_the_certified_method_only_for_a_known_family(spec, family, capsys):
    model = load_spec(EX / spec)
    assert (family_of(model) is not None) == family
    assert _auto_method(_args(), model) == ("homotopy" if family else "multistart")
    out = capsys.readouterr().out
    assert ("method homotopy (certified" in out) == family and ("not certified complete" in out) == (not family)


def test_a_scheduler_keeps_the_cluster_method():
    assert _auto_method(_args(scheduler="tcp://127.0.0.1:9"), load_spec(EX / "fourbar_path.toml")) == "multistart"


def test_rigid_starts_keep_the_distances_to_the_prescribed_point():
    model = load_spec(EX / "fourbar_path.toml")
    box = start_box(model, poses="rigid")
    for row in sobol_starts(box, 4, 1):
        m = start_model(model, box, row)
        P = m.entities["3"].initial
        for a, b in (("1", "3"), ("2", "3"), ("1", "2")):
            d = [np.linalg.norm((m.entities[a].initial[pp] if a != "3" else P[pp])
                                - (m.entities[b].initial[pp] if b != "3" else P[pp])) for pp in m.precision_points]
            assert np.ptp(d) < 1e-9 * max(d)


@pytest.mark.slow   # the whole certified run with classification: ~30 s idle
def test_explore_with_defaults_lists_every_real_design_and_says_it_is_certified(tmp_path, capsys):
    assert main(["explore", str(EX / "fourbar_path.toml"), "--starts", "2000", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "method homotopy (certified" in out
    assert "certified: all 36 isolated solutions (18 real)" in out
    assert sum(line.startswith("  real ") for line in out.splitlines()) == 18


def test_default_poses_are_rigid_where_they_apply():
    from natsynth.explore.starts import default_poses

    assert default_poses(load_spec(EX / "fourbar_path.toml")) == "rigid"
    assert default_poses(load_spec(EX / "wiper_linkage1.toml")) == "independent"


def test_a_stage_can_print_more_often_than_the_default(monkeypatch):
    """homotopy's path counter asks for a line every 2 s (the issue: silent for minutes)."""
    import io
    import time

    import natsynth.progress as progress

    monkeypatch.setenv("NATSYNTH_PROGRESS", "1")
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    buf = io.StringIO()
    with progress.Stage("paths", total=10, unit="paths", stream=buf, every=0.02) as st:
        st.done = 4
        time.sleep(0.2)
    lines = buf.getvalue().splitlines()
    assert len(lines) >= 4 and "4/10 paths" in lines[1]   # 0.2 s at 0.02 s: many lines, not one per EVERY_S
    assert progress.EVERY_S > 0.2
