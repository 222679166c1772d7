"""``natsynth.run`` (issue 27 item 4): a notebook-style script gets a result object, curves and a
figure, from the same run and files as the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import natsynth
from natsynth.errors import CLIError

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def five_link():
    return natsynth.run(EX / "five_link_motion.toml")


def test_result_object_of_a_pass(five_link):
    r = five_link
    assert r.ok and r.code == 0 and r.failed == []
    v = json.loads((r.folder / "validation.json").read_text())
    assert r.checks == v["checks"] and v["ok"] is True
    assert r.design == json.loads((r.folder / "result.json").read_text())["design"]
    assert "RESULT: PASS" in r.log                        # the CLI's report, not printed


def test_curves_are_dataframes_of_the_written_tables(five_link):
    mj = five_link.curves["mujoco"]
    assert isinstance(mj, pd.DataFrame) and mj.columns[0] == "drive_mm" and len(mj) == 201
    text = (five_link.folder / "curves_mujoco.csv").read_text().splitlines()
    assert text[0].split(",") == list(mj.columns)
    assert np.array_equal(mj.iloc[-1].to_numpy(), np.array(text[-1].split(","), float))


def test_plot_and_notebook_view(five_link):
    fig = five_link.plot()
    assert 1 <= len(fig.axes) <= 3
    with pytest.raises(KeyError, match="no column 'nope'"):
        five_link.plot(["nope"])
    html = five_link._repr_html_()
    assert "PASS" in html and "Every requirement was checked and met" in html and "body{" not in html


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_a_failing_run_and_a_check(tmp_path):
    r = natsynth.run(EX / "fourbar_path_check.toml", tmp_path / "o", check=True, steps=31)
    assert not r.ok and r.code == 1
    assert [c["name"] for c in r.failed] == ["precision points on one branch, in order (circuit/branch/order defect)"]
    assert r.log.startswith("natsynth check: the design as given")


def test_spatial_model_keyframes_equal_the_precision_poses(five_link):
    from test_report_html import assert_keyframes_are_the_precision_points

    assert_keyframes_are_the_precision_points(five_link.folder)   # result.json in m: the MJCF's unit


@pytest.mark.slow
def test_a_failed_synthesis_after_a_good_run_reports_itself(tmp_path):
    # the failed run's set carries the previous set's files: the result must be this run's
    good = natsynth.run(EX / "fourbar_guidance.toml", tmp_path / "o")
    assert good.ok and good.checks
    bad = natsynth.run(EX / "fourbar_path_guarded.toml", tmp_path / "o")
    assert not bad.ok and bad.code == 1 and bad.outcome == "not_solved"
    assert bad.checks == [] and bad.curves == {} and "L1A" in bad.design
    assert json.loads((tmp_path / "o" / "result.failed.json").read_text())["design"] == bad.design


@pytest.mark.parametrize("spec", [123, None, b"five_link.toml", ["a.toml"]], ids=repr)
def test_a_spec_that_is_no_path_is_named_in_one_line(spec):
    with pytest.raises(CLIError, match=r"^natsynth.run: spec: expected a file path .*, got ") as e:
        natsynth.run(spec)
    assert "\n" not in str(e.value) and e.value.code == 2
