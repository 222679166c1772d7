"""The one error path: one line, the right exit status, no traceback — for bad outputs in every
command, unexpected errors, Ctrl-C / SIGTERM while the imports run, and a closed stdout."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from natsynth.cli import main

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}


def _one_line(capsys, code, got, *needles):
    """Exit ``code``, one error line holding each needle; returns (line, stdout)."""
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert got == code, err
    assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0], out


@pytest.fixture
def files(tmp_path):
    spec = tmp_path / "spec.toml"
    shutil.copy(EX / "wiper_linkage1.toml", spec)
    (tmp_path / "plain").write_text("a regular file\n")
    (tmp_path / "folder").mkdir()
    (tmp_path / "m.xml").write_text("<mujoco/>\n")
    return tmp_path


# (command line, option named in the error); {t} is the temp folder. Every case must fail before any
# work starts (the spec is a real one, so a late check would show up as a synthesis first).
BAD_OUTPUTS = [
    ("synthesize {t}/spec.toml -o {t}/folder", "-o", "existing folder"),
    ("synthesize {t}/spec.toml -o {t}/plain/r.json", "-o", "not a folder"),
    ("synthesize {t}/spec.toml -o {t}/spec.toml", "-o", "is the input"),
    ("export {t}/spec.toml -o {t}/folder", "-o", "existing folder"),
    ("export {t}/spec.toml -o {t}/plain/m.xml", "-o", "not a folder"),
    ("export {t}/spec.toml -o {t}/spec.toml", "-o", "is the input"),
    ("validate {t}/m.xml -o {t}/folder", "-o", "existing folder"),
    ("validate {t}/m.xml --csv {t}/plain/c.csv", "--csv", "not a folder"),
    ("validate {t}/m.xml --csv {t}/m.xml", "--csv", "is the input"),
    ("validate {t}/m.xml -o {t}/same --csv {t}/same", "--csv", "also the -o output"),
    ("run {t}/spec.toml --out {t}/plain", "--out", "not a folder"),
    ("run {t}/spec.toml --out {t}/plain/out", "--out", "not a folder"),
    ("run {t}/spec.toml --out {t}", "--out", "holds the input"),
]


@pytest.mark.parametrize("cmd, option, problem", BAD_OUTPUTS)
def test_an_unusable_output_is_one_line_before_any_work(files, capsys, cmd, option, problem):
    before = {p: p.read_bytes() for p in files.rglob("*") if p.is_file()}
    line, out = _one_line(capsys, 2, main(cmd.format(t=files).split()), option, problem)
    assert f": {option}: " in line
    assert {p: p.read_bytes() for p in files.rglob("*") if p.is_file()} == before  # nothing written
    assert out == ""  # refused before any work: no synthesis summary, no sweep


READ_ONLY = r"""
import io, json, sys
from contextlib import redirect_stderr
from natsynth.cli import main
t = sys.argv[1]
out = []
for cmd in (["synthesize", f"{t}/spec.toml", "-o", f"{t}/ro/r.json"],
            ["export", f"{t}/spec.toml", "-o", f"{t}/ro/m.xml"],
            ["validate", f"{t}/m.xml", "-o", f"{t}/ro/v.json"],
            ["validate", f"{t}/m.xml", "--csv", f"{t}/ro/c.csv"],
            ["run", f"{t}/spec.toml", "--out", f"{t}/ro/out"]):
    buf = io.StringIO()
    with redirect_stderr(buf):
        rc = main(cmd)
    out.append([rc, buf.getvalue()])
print(json.dumps(out))
"""


def test_a_read_only_folder_is_refused_by_every_command():
    """As root every folder is writable: there the commands run without the capabilities that
    override file permissions (CAP_DAC_OVERRIDE), as an ordinary user would."""
    t = Path(tempfile.mkdtemp(prefix="natsynth-ro-"))
    try:
        shutil.copy(EX / "wiper_linkage1.toml", t / "spec.toml")
        (t / "m.xml").write_text("<mujoco/>\n")
        (t / "ro").mkdir()
        os.chmod(t / "ro", 0o555)
        cmd = [sys.executable, "-c", READ_ONLY, str(t)]
        if os.geteuid() == 0:
            if shutil.which("setpriv") is None:
                pytest.skip("root without setpriv: no way to make a folder read-only for us")
            cmd = ["setpriv", "--inh-caps=-all", "--bounding-set=-dac_override,-dac_read_search", *cmd]
        p = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=t, timeout=120)
        assert p.returncode == 0, p.stderr
        for rc, err in json.loads(p.stdout):
            lines = err.strip().splitlines()
            assert rc == 2 and len(lines) == 1 and "is not writable" in lines[0], err
        assert os.listdir(t / "ro") == []
    finally:
        os.chmod(t / "ro", 0o755)
        shutil.rmtree(t)


def test_usage_errors_are_one_line(capsys):
    _one_line(capsys, 2, main(["run", str(EX / "wiper_linkage1.toml")]), "--out", "--help")
    _one_line(capsys, 2, main(["synthesize", "x.toml", "--method", "newton"]), "--method")
    _one_line(capsys, 2, main(["frobnicate"]), "frobnicate")


def test_an_unexpected_error_is_one_internal_line_and_debug_shows_the_traceback(tmp_path, capsys, monkeypatch):
    import natsynth.synth.spec.load as synth_spec

    def boom(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(synth_spec, "load_spec", boom)
    spec = str(EX / "wiper_linkage1.toml")
    assert main(["synthesize", spec]) == 3
    err = capsys.readouterr().err
    assert err.strip() == "natsynth: internal error: ZeroDivisionError: a bug (run with --debug for the traceback)"
    assert main(["synthesize", spec, "--debug"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err


@pytest.mark.parametrize("exc, needles", [
    (PermissionError(13, "Permission denied", "/x/spec.toml"), ["/x/spec.toml: Permission denied"]),
    (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"), ["wiper_linkage1.toml: not UTF-8 text"]),
    (json.JSONDecodeError("Expecting value", "x", 0), ["wiper_linkage1.toml: invalid JSON"]),
    (OSError(28, "No space left on device"), ["No space left on device"]),
])
def test_expected_error_types_are_one_line_exit_2(capsys, monkeypatch, exc, needles):
    import natsynth.synth.spec.load as synth_spec

    def fail(*a, **k):
        raise exc

    monkeypatch.setattr(synth_spec, "load_spec", fail)
    _one_line(capsys, 2, main(["synthesize", str(EX / "wiper_linkage1.toml")]), *needles)


def test_an_export_error_names_the_input(tmp_path, capsys, monkeypatch):
    from natsynth import mjcf_export

    def fail(*a, **k):
        raise mjcf_export.ExportError("moving points ['3'] belong to no [[body]]")

    monkeypatch.setattr(mjcf_export, "export_mjcf", fail)
    src = str(EX / "wiper_linkage1.toml")
    _one_line(capsys, 2, main(["export", src, "-o", str(tmp_path / "m.xml")]), f"{src}: export: moving points")


def test_the_entry_point_loads_nothing_heavy_before_its_handlers():
    """Ctrl-C is only handled once natsynth.cli runs: importing it must not pull in numpy & co."""
    code = "import sys, natsynth.cli; print(sorted(m for m in ('numpy', 'scipy', 'mujoco', 'matplotlib', 'synth') " \
           "if m in sys.modules))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=60)
    assert p.stdout.strip() == "[]", p.stdout + p.stderr


def _catches_sigterm(pid: int) -> bool:
    """natsynth.cli's first lines ran: its handler for SIGTERM is installed (Python's is not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:")), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def _start_synthesize() -> tuple[subprocess.Popen, float]:
    """natsynth synthesize started and past its first lines (its SIGTERM handler is in)."""
    p = subprocess.Popen([sys.executable, "-m", "natsynth.cli", "synthesize", str(EX / "fourbar_path.toml")],
                         cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not _catches_sigterm(p.pid) and p.poll() is None and time.monotonic() - t0 < 20:
        time.sleep(0.002)
    return p, time.monotonic()


@pytest.fixture(scope="module")
def import_time() -> float:
    """How long this machine's run lasts after the handler goes in (imports, then the solve):
    the delays below are fractions of it, so the signal lands inside the run on a fast machine
    too (a fixed 0.3 s outlived the whole run on one)."""
    p, t = _start_synthesize()
    p.communicate(timeout=60)
    assert p.returncode == 0
    return time.monotonic() - t


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to see the handler go in")
@pytest.mark.parametrize("sig, frac", [(signal.SIGINT, 0.0), (signal.SIGINT, 0.05), (signal.SIGINT, 0.1),
                                       (signal.SIGINT, 0.3), (signal.SIGTERM, 0.05)])
def test_a_signal_while_the_imports_run_is_one_line(sig, frac, import_time):
    for _ in range(4):  # a run that ended before the signal tested nothing: again, sooner
        p, _ = _start_synthesize()
        time.sleep(frac * import_time)  # numpy/scipy are loading: the signal lands inside them
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
        if p.returncode != 0:
            break
        frac /= 2  # this run was faster than the one that set import_time (the machine's load)
    assert p.returncode == 128 + sig, (p.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"natsynth: error: interrupted by {signal.Signals(sig).name}")


def test_a_closed_stdout_ends_quietly():
    """``natsynth synthesize … | head -c 10``: the reader is gone before the summary is printed."""
    p = subprocess.Popen([sys.executable, "-m", "natsynth.cli", "synthesize", str(EX / "fourbar_path.toml")],
                         cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()
    err = p.stderr.read()
    p.wait(timeout=60)
    assert p.returncode == 141, err  # 128 + SIGPIPE, as a shell reports for `yes | head`
    assert err == ""
