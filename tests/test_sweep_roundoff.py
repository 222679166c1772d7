"""A sweep whose first station lies within round-off of the reference pose settles like any other.

On one machine the wiper stage-2 design came out with its crank at 3.03e-35 rad instead of 0 at
precision point 1; the sweep started there, and the secant predictor divided by that spacing (a
factor 1e33): "Nan, Inf or huge value in QPOS". The reference here is the same sweep started
exactly at the reference: every station both sweeps share must agree to the settling tolerance.
"""

from pathlib import Path

import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize
from natsynth.validate import SettleOptions, Sweeper
from natsynth.validate.settle import MAX_EXTRAPOLATION

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module", params=["wiper_linkage1.toml", "wiper_linkage2.toml"])
def wiper_xml(request, tmp_path_factory):
    m = load_spec(EX / request.param)
    r = synthesize(m, **solver_options(m))
    path = tmp_path_factory.mktemp("wiper") / "wiper.xml"
    path.write_text(export_mjcf(m, r.design, r.coordinates["1"]))
    return str(path)


@pytest.mark.parametrize("eps", [1e-20, 3e-35, -3e-35, 1e-13])
def test_first_station_within_roundoff_of_reference(wiper_xml, eps):
    sw = Sweeper(wiper_xml)
    base = sw.default_values(24)
    assert base[0] == sw.reference            # the default sweep starts at the reference pose
    exact = sw.run(base, warn=False)
    assert exact.settled.all()
    crowded = np.concatenate([[sw.reference + eps], base[1:]])
    got = sw.run(crowded, warn=False)
    assert got.settled.all(), got.messages
    assert not any("Nan" in msg for msg in got.messages), got.messages
    tol = 1e3 * SettleOptions().tol           # what a sweep judges a settled state by
    np.testing.assert_allclose(got.paths[1:], exact.paths[1:], atol=tol * 10, rtol=0)


def test_predictor_refuses_an_extrapolation_beyond_its_history(wiper_xml):
    sw = Sweeper(wiper_xml)
    st = sw.st
    q = st.d.qpos.copy()
    before = q.copy()
    # spacing 1e-20, step 0.1: a factor 1e19 on the difference of two states
    assert not st.predict(None, q, q, (np.nan, 1e-20, 0.0, 0.1))
    np.testing.assert_array_equal(st.d.qpos, before)
    # within MAX_EXTRAPOLATION of the spacing it extrapolates (here two equal states: no move)
    assert st.predict(None, q, q, (np.nan, -0.1, 0.0, 0.1 * MAX_EXTRAPOLATION))
    # a crowded oldest state drops the quadratic to the secant instead of refusing
    assert st.predict(q, q, q, (-1e-20 - 0.1, -0.1, 0.0, 0.1))
