"""Interrupted at random (issue 23's acceptance): ``explore``, ``tune``, ``homotopy``, ``sensitivity``
and ``montecarlo``, each hit 20 times by SIGINT, SIGTERM or SIGKILL at a random moment of a run,
leave the previous output set or the new one — never a mix, never nothing — and their inputs
untouched (tests/interrupt_driver.py does the trials in forked children). And a signal as a
command ends never kills it by the signal without a word (Python's shutdown resets handlers)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "NATSYNTH_PROGRESS": "0"}
TRIALS = 20


@pytest.mark.slow
@pytest.mark.parametrize("command", ["explore", "tune", "homotopy", "sensitivity", "montecarlo"])
def test_interrupted_at_random_leaves_the_old_set_or_the_new_one(command, tmp_path):
    if command == "homotopy":
        from natsynth.synth.homotopy import available

        if not available():
            pytest.skip("the homotopy extra is not installed")
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "interrupt_driver.py"), command, str(TRIALS), "2026",
                        str(tmp_path)], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    assert rep["problems"] == [], json.dumps(rep["problems"], indent=1)[:3000]
    outcomes = rep["outcomes"]
    assert len(outcomes) == TRIALS
    # the delays spread over the whole run: some trials cut it, some let it finish or commit
    assert any(o["exit"] != 0 for o in outcomes) and any(o["changed"] for o in outcomes), outcomes


@pytest.mark.slow
def test_a_signal_as_the_command_ends_is_never_a_silent_death(tmp_path):
    """SIGINT within ~50 ms of the command printing its report (stdout, a pipe, is flushed as the
    command ends): the process exits with its status or 130 and one line, never killed by the
    signal. Before: 1-4 of 16 runs died by SIGINT with no message in the last ~50 ms (Python's
    shutdown puts SIG_DFL back for handlers of its own)."""
    import random

    rng = random.Random(7)
    spec = ROOT / "examples" / "fourbar_path.toml"
    codes = []
    for _ in range(16):
        p = subprocess.Popen([sys.executable, "-m", "natsynth.cli", "synthesize", str(spec)], cwd=tmp_path, env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        p.stdout.read(1)  # the report arrives: the command is over, the interpreter about to shut down
        time.sleep(rng.uniform(0.0, 0.05))
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
        p.stdout.read()
        err = p.stderr.read().decode()
        p.wait(timeout=60)
        codes.append(p.returncode)
        assert p.returncode in (0, 130), (p.returncode, err)
        if p.returncode == 130:
            assert len(err.strip().splitlines()) == 1 and err.startswith("natsynth: error: "), err
    assert codes
