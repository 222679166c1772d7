"""Interrupt one command at random, many times: ``python tests/interrupt_driver.py COMMAND TRIALS SEED DIR``
prints a JSON list of violations (empty: every trial left the previous set or the new one) and
the trials' outcomes (used by tests/test_output_interrupts.py).

The driver imports natsynth once, runs the command once for real (the previous set every trial
starts from, and the timing), then per trial forks a child that runs ``natsynth.cli.main(argv)``
and hits it after a random delay of up to 1.5 times that run's duration with SIGINT, SIGTERM or SIGKILL. The
expensive science (the synthesis, the homotopy tracking, the multi-start solves) is computed
once and served from a cache in the children, so a trial is mostly what is under test: writing
the set. Two argument variants alternate, so a new set differs from the previous one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EX = ROOT / "examples"
SUSP = EX / "suspensions"
sys.path.insert(0, str(HERE))
os.environ["NATSYNTH_PROGRESS"] = "0"  # no timer threads in a process that forks
os.environ.setdefault("MPLBACKEND", "Agg")


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _cached(module, name: str, key=None) -> None:
    """``module.name`` computed once per key (its arguments' repr by default), then served."""
    real, memo = getattr(module, name), {}

    @functools.wraps(real)
    def f(*a, **kw):
        k = key(*a, **kw) if key else repr((a, sorted(kw.items())))
        if k not in memo:
            memo[k] = real(*a, **kw)
        return memo[k]

    setattr(module, name, f)


def _rows_key(*a, **kw):
    return repr([x.tobytes() if hasattr(x, "tobytes") else repr(x) for x in a[2:]]) + repr(kw)


def _figure(*a, **kw) -> None:
    """A figure's file, written in place like matplotlib's savefig (a trial's time goes to the set)."""
    path = next(x for x in (*a, *kw.values()) if isinstance(x, (str, Path)) and str(x).endswith(".png"))
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n" + repr(a[:1]).encode()[:200])


def setup(command: str, d: Path) -> tuple[list[list[str]], list[Path]]:
    """The two argv variants and the input files of ``command`` (inputs copied into ``d/in``)."""
    import serial_cluster

    import natsynth.explore.plots as plots
    import natsynth.plots_suspension as ps

    serial_cluster.install()
    for mod, name in ((plots, "bars_png"), (plots, "band_png"), (plots, "atlas_png"), (ps, "plot_curves")):
        setattr(mod, name, _figure)
    (d / "in").mkdir()
    out = str(d / "out")
    if command == "tune":
        import natsynth.synth.suspension.tuning as hs

        (d / "in" / "hp.toml").write_bytes((SUSP / "double_wishbone.toml").read_bytes())
        task = (SUSP / "double_wishbone_bump_steer.toml").read_text().replace("steps = 17", "steps = 9")
        task = task.replace('hardpoints = "double_wishbone.toml"', 'hardpoints = "hp.toml"')
        (d / "in" / "task.toml").write_text(task)
        _cached(hs, "solve_motion", key=lambda task: "one task")
        _cached(hs, "solve", key=lambda task: "one task")
        ins = [d / "in" / "task.toml", d / "in" / "hp.toml"]
        return [["tune", str(ins[0]), "--steps", s, "--out", out] for s in ("9", "11")], ins
    if command in ("sensitivity", "montecarlo"):
        import natsynth.explore.montecarlo as mc
        import natsynth.explore.sensitivity as se

        spec = d / "in" / "five_link.toml"
        spec.write_bytes((EX / "five_link.toml").read_bytes())
        for mod in (se, mc):
            _cached(mod, "compute", key=lambda model, spec, t=100.0, p=21: (spec, t, p))
        _cached(se, "nominal", key=lambda model, spec: spec)
        if command == "sensitivity":
            return [["sensitivity", str(spec), "--points", p, "--out", out] for p in ("5", "7")], [spec]
        return [["montecarlo", str(spec), "--tolerance", "1=0.5", "--samples", "3", "--points", "5", "--seed", s,
                 "--out", out] for s in ("1", "2")], [spec]
    if command == "explore":
        import natsynth.explore.work as work

        spec = d / "in" / "fourbar_path.toml"
        spec.write_bytes((EX / "fourbar_path.toml").read_bytes())
        _cached(work, "solve_batch", key=_rows_key)
        _cached(work, "classify", key=lambda model, design, coords, tol=1e-6: repr(sorted(design.items())))
        return [["explore", str(spec), "--method=multistart", "--starts", "3", "--prove", "0", "--seed", s,
                 "--out", out]
                for s in ("1", "2")], [spec]
    if command == "homotopy":
        import natsynth.synth.homotopy as sh
        from test_homotopy import _spec_text

        spec = d / "in" / "dyad.toml"
        spec.write_text(_spec_text())
        # one tracking for both variants (a real one, ~5 s): a new set is told by its id
        _cached(sh, "homotopy_solutions", key=lambda model, **kw: "one system")
        return [["homotopy", str(spec), "--start-system", "total_degree", "--workers", "1", "--seed", s,
                 "--out", out] for s in ("1", "2")], [spec]
    raise SystemExit(f"unknown command {command}")


def child(argv: list[str], err_path: str, mask) -> None:
    fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 2)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a signal held since the fork lands now, in err_path
    try:
        from natsynth.cli import main

        sys.argv = ["natsynth", *argv]
        rc = main()  # as the console script calls it: a signal after the command is ignored, not the caller's
    except BaseException:  # noqa: BLE001 — a traceback is a finding: exit 99 says so
        import traceback

        traceback.print_exc()
        rc = 99
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def run_child(argv: list[str], err_path: str, hit_after: float | None = None, sig: int | None = None):
    # forked with SIGINT/SIGTERM held: one that comes before the child's stderr is the trial's file
    # would print its line into this driver's stderr
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    pid = os.fork()
    if pid == 0:
        child(argv, err_path, mask)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    if hit_after is not None:
        time.sleep(hit_after)
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass
    _, status = os.waitpid(pid, 0)
    return pid, status


def check_set(out: Path) -> tuple[str | None, str | None]:
    """(the set id ``out`` shows, a problem or None)."""
    from natsynth.outputset import MANIFEST, read_manifest

    if not os.path.lexists(out):
        return None, "no --out at all"
    m = read_manifest(out)
    if m is None:
        return None, "--out shows no manifest"
    real = Path(os.path.realpath(out))
    files = {str(p.relative_to(real)) for p in real.rglob("*") if p.is_file()} - {MANIFEST}
    if files != set(m["files"]):
        return m["id"], f"a mix: {sorted(files ^ set(m['files']))[:4]}"
    for name, rec in m["files"].items():
        if sha(real / name) != rec["sha256"]:
            return m["id"], f"{name} changed since its set was made"
    return m["id"], None


def main() -> None:
    command, trials, seed, d = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
    import natsynth.cli  # noqa: F401 — the imports, once, before any fork
    import natsynth.explore.explore  # noqa: F401
    from natsynth.outputset import store_of

    variants, inputs = setup(command, d)
    out = d / "out"
    err = str(d / "stderr.txt")
    problems, outcomes = [], []
    t0 = time.monotonic()
    # the children fork from this process: compute once here so each child reuses the cache
    from natsynth.cli import main as cli_main

    with open(os.devnull, "w") as null:
        so = sys.stdout
        sys.stdout = null
        try:
            for v in variants:
                if cli_main(v) != 0:
                    raise SystemExit(f"{v}: did not run cleanly")
        finally:
            sys.stdout = so
    # the children inherit natsynth's first handler across the fork, as a process started by
    # ``python -m natsynth.cli`` has it from its first line: without it, the few instructions between
    # the fork and main() installing it are this driver's window (a SIGTERM there killed a child
    # silently, exit -15), not natsynth's
    from natsynth.cli import _early

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _early)
    t = time.monotonic()
    run_child(variants[0], err)
    duration = time.monotonic() - t
    stamp = {str(p): sha(p) for p in inputs}
    rng = random.Random(seed)
    for k in range(trials):
        before, why = check_set(out)
        sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
        # up to 1.5 runs: the trials' runs vary by tens of per cent on a shared machine, and with
        # 1.05 a run of 20 trials once ended with no trial past the commit (no new set seen)
        delay = rng.uniform(0.0, duration * 1.5)
        pid, status = run_child(variants[k % 2], err, delay, sig)
        code = os.waitstatus_to_exitcode(status)
        text = Path(err).read_text(errors="replace")
        after, why = check_set(out)
        o = {"trial": k, "signal": signal.Signals(sig).name, "delay_s": round(delay, 3), "exit": code,
             "changed": after != before}
        outcomes.append(o)
        bad = []
        if why:
            bad.append(why)
        if code not in (0, 130, 143, -9):
            bad.append(f"exit {code}: {text[-300:]}")
        if code in (130, 143) and (len(text.strip().splitlines()) != 1 or "interrupted by" not in text):
            bad.append(f"stderr not one line: {text[-300:]!r}")
        if code == 0 and after == before:
            bad.append("exit 0 but the set did not change")
        if code != -9 and any(n.startswith(f".stage-{pid}-") for n in os.listdir(store_of(out))):
            bad.append("a staging folder left by a run that was not killed -9")
        if {str(p): sha(p) for p in inputs} != stamp:
            bad.append("an input changed")
        if bad:
            problems.append({**o, "problems": bad})
    _, status = run_child(variants[0], err)  # a last complete run sweeps whatever kill -9 left
    left = sorted(n for n in os.listdir(store_of(out)) if n not in (".lock", ".natsynth-output-sets"))
    if os.waitstatus_to_exitcode(status) != 0 or len(left) != 1:
        problems.append({"trial": "final", "problems": [f"exit {os.waitstatus_to_exitcode(status)}, store {left}"]})
    print(json.dumps({"command": command, "run_s": round(duration, 3), "total_s": round(time.monotonic() - t0, 1),
                      "problems": problems, "outcomes": outcomes}))


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as _t:
        if len(sys.argv) < 5:
            sys.argv.append(_t)
        main()
