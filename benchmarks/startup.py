"""Start-up of the CLI: where the wall time of a short command goes (issue 12, item 6).

    python3 benchmarks/startup.py [--repeats 7] [--run]

Two kinds of rows, each from fresh subprocesses (a warm interpreter would hide exactly what is
measured here):

* ``-X importtime``: one run of a command; the sum of the top-level cumulative import times, the
  number of modules imported and the ten costliest top-level imports. ``-X importtime`` itself
  slows every import, so these are for *where* the time goes, not for the wall target.
* wall time: the median of ``repeats`` runs (after one warm-up for the file cache) of
  ``python -c pass``, ``import numpy`` and the command itself, with the load average before and
  after (the dev machine is shared; a busy core doubles these times).

Bytecode: the dev sessions run with ``PYTHONDONTWRITEBYTECODE=1`` and the checkout has no
``__pycache__``, so every start compiles all of synth from source (~0.2 s of a 0.4 s
``synthesize`` on the loaded machine) -- not what an installed package does. The rows run with
bytecode cached in a temporary ``PYTHONPYCACHEPREFIX`` (written by the warm-up, the checkout is
left alone); one more row times ``synthesize`` the way the environment runs it.

Nothing here asserts on time; ``tests/test_startup.py`` checks which modules a command imports.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FOURBAR = ROOT / "examples" / "fourbar_path.toml"
FIVE_LINK_MOTION = ROOT / "examples" / "five_link_motion.toml"
# what a plain ``natsynth synthesize`` must not load (tests/test_startup.py asserts it)
HEAVY = ("mujoco", "matplotlib", "scipy", "natsynth.synth.homotopy", "natsynth.pipeline", "natsynth.figures",
         "natsynth.checks")
_LINE = re.compile(r"^import time:\s*(\d+)\s*\|\s*(\d+)\s*\| ( *)(\S+)\s*$")  # self µs | cumulative µs | name


def _env(root: Path, pycache: str | None = None) -> dict[str, str]:
    """The environment of a measured run; ``pycache``: a folder for cached bytecode (None: as
    this process's environment has it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.pop("PYTHONPROFILEIMPORTTIME", None)
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pycache
    return env


def _load() -> tuple[float, float, float] | None:
    return os.getloadavg() if hasattr(os, "getloadavg") else None


def import_profile(args: list[str], root: Path = ROOT, top: int = 10, exclude: frozenset[str] = frozenset(),
                   repeats: int = 1, pycache: str | None = None) -> dict[str, Any]:
    """One ``python -X importtime ARGS`` run in ``root``: total import time (sum of the top-level
    cumulative times, s), modules imported, the ``top`` costliest top-level imports and which of
    ``HEAVY`` were loaded. Top-level imports named in ``exclude`` (the interpreter's own start-up,
    ``site`` and ``encodings``: see ``startup_rows``) and everything under them are left out. With
    ``repeats`` > 1, the run of median total import time (a loaded machine makes single runs vary
    by ±30 %)."""
    if repeats > 1:
        runs = sorted((import_profile(args, root, top, exclude, 1, pycache) for _ in range(repeats)),
                      key=lambda r: r["import_s"])
        return {**runs[len(runs) // 2], "import_s_all": [r["import_s"] for r in runs]}
    p = subprocess.run([sys.executable, "-X", "importtime", *args], cwd=root, env=_env(root, pycache),
                       capture_output=True, text=True)
    # a module's line comes after those of the imports it made (deeper indent), so read backwards
    names, first, skip_deeper = [], [], False
    for ln in reversed(p.stderr.splitlines()):
        m = _LINE.match(ln)
        if not m:
            continue
        if not m.group(3):  # no indent: imported by the program, not by another import
            skip_deeper = m.group(4) in exclude
            if not skip_deeper:
                first.append((m.group(4), int(m.group(2)) * 1e-6))
        if not skip_deeper:
            names.append(m.group(4))
    heavy = sorted({h for n in names for h in HEAVY if n == h or n.startswith(h + ".")})  # which of HEAVY
    return {"returncode": p.returncode, "import_s": sum(t for _, t in first), "modules": len(names),
            "top": sorted(first, key=lambda nt: -nt[1])[:top], "heavy": heavy}


def wall_time(args: list[str], repeats: int = 7, root: Path = ROOT, pycache: str | None = None) -> dict[str, Any]:
    """Median/min/max wall time of ``repeats`` fresh ``python ARGS`` runs (one warm-up first), in
    the format of ``benchmarks/run.py``'s ``measure``, plus the exit codes and the load average
    before and after."""
    env, cmd = _env(root, pycache), [sys.executable, *args]
    subprocess.run(cmd, cwd=root, env=env, capture_output=True)
    before, ts, codes = _load(), [], set()
    for _ in range(repeats):
        t = time.perf_counter()
        codes.add(subprocess.run(cmd, cwd=root, env=env, capture_output=True).returncode)
        ts.append(time.perf_counter() - t)
    med = statistics.median(ts)
    return {"median_s": med, "min_s": min(ts), "max_s": max(ts), "repeats": len(ts),
            "spread": (max(ts) - min(ts)) / med if med > 0 else 0.0, "exit_codes": sorted(codes),
            "load_before": before, "load_after": _load()}


def _cli(*words: str) -> list[str]:
    return ["-m", "natsynth.cli", *words]


def _profile_row(case: str, prof: dict[str, Any]) -> dict[str, Any]:
    return {"group": "startup", "case": case, "time": None, **prof,
            "extra": f"imports {prof['import_s'] * 1e3:.0f} ms (-X importtime), {prof['modules']} modules beyond "
                     f"the bare interpreter's; heavy: {prof['heavy'] or 'none'}; top: "
                     + ", ".join(f"{n} {t * 1e3:.0f}" for n, t in prof["top"][:6])}


def startup_rows(repeats: int = 7, root: Path = ROOT, with_run: bool = False) -> list[dict[str, Any]]:
    """Rows ``{"group": "startup", "case": ..., "time": {...} | None, ...}`` (``benchmarks/run.py``'s
    ``Table.row(**row)`` prints them): the import profile and the wall time of ``natsynth
    synthesize examples/fourbar_path.toml`` against ``python -c pass`` and ``import numpy``, all
    with cached bytecode, and the command's wall time without (as this environment runs it); with
    ``with_run``, also ``natsynth run examples/five_link_motion.toml`` (output in a temporary
    folder, wall time from max(3, repeats // 2) runs: one takes a second or more). The rows with
    a target carry ``target_s``."""
    import tempfile

    rows: list[dict[str, Any]] = []
    synth_cmd = _cli("synthesize", str(FOURBAR))
    with tempfile.TemporaryDirectory() as pyc:
        bare = frozenset(n for n, _ in import_profile(["-c", "pass"], root, top=1000, pycache=pyc)["top"])
        floor = wall_time(["-c", "pass"], repeats, root, pyc)
        numpy = wall_time(["-c", "import numpy"], repeats, root, pyc)
        for case, t in (("python -c pass", floor), ("python -c 'import numpy'", numpy)):
            rows.append({"group": "startup", "case": f"wall: {case}", "time": t, "extra": f"load {t['load_before']}"})
        t = wall_time(synth_cmd, repeats, root, pyc)  # its warm-up writes synth's bytecode
        # what every command pays before it runs (the parser, the error path, synth's package)
        rows.append(_profile_row("importtime: import natsynth.cli, natsynth.cli_synthesize",
                                 import_profile(["-c", "import natsynth.cli, natsynth.cli_synthesize"], root,
                                                exclude=bare,
                                                repeats=max(1, repeats // 2), pycache=pyc)))
        rows.append(_profile_row("importtime: natsynth synthesize fourbar_path",
                                 import_profile(synth_cmd, root, exclude=bare, repeats=max(1, repeats // 2),
                                                pycache=pyc)))
        rows.append({"group": "startup", "case": "wall: natsynth synthesize fourbar_path.toml", "time": t,
                     "baseline_time": numpy, "target_s": 0.25,
                     "extra": f"exit {t['exit_codes']}; {(t['median_s'] - numpy['median_s']) * 1e3:.0f} ms above "
                              f"python + numpy; load {t['load_before']} -> {t['load_after']}"})
        if with_run:
            with tempfile.TemporaryDirectory() as d:
                run_cmd = _cli("run", str(FIVE_LINK_MOTION), "--out", str(Path(d) / "out"))
                t = wall_time(run_cmd, max(3, repeats // 2), root, pyc)
                # what a run cannot do without: the interpreter, numpy, MuJoCo and matplotlib's
                # pyplot (Agg), imported and nothing else: the floor under the 1.3 s target
                imp = wall_time(["-c", "import numpy, mujoco, matplotlib; matplotlib.use('Agg'); "
                                 "import matplotlib.pyplot"], max(3, repeats // 2), root, pyc)
                rows.append({"group": "startup", "case": "wall: import numpy, mujoco, matplotlib.pyplot",
                             "time": imp, "extra": f"the floor of any run; load {imp['load_before']}"})
                rows.append(_profile_row("importtime: natsynth run five_link_motion",
                                         import_profile(run_cmd, root, exclude=bare, pycache=pyc)))
                rows.append({"group": "startup", "case": "wall: natsynth run five_link_motion.toml", "time": t,
                             "baseline_time": imp, "target_s": 1.3,
                             "extra": f"exit {t['exit_codes']}; {(t['median_s'] - imp['median_s']) * 1e3:.0f} ms "
                                      f"above its imports; load {t['load_before']} -> {t['load_after']}"})
    cold = wall_time(synth_cmd, repeats, root)
    rows.append({"group": "startup", "case": "wall: natsynth synthesize fourbar_path.toml, env's bytecode",
                 "time": cold, "extra": f"PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r}: "
                 f"synth compiled from source unless a __pycache__ exists; load {cold['load_before']}"})
    return rows


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--run", action="store_true", help="also natsynth run examples/five_link_motion.toml")
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to measure (e.g. an older commit's export)")
    a = ap.parse_args(argv)
    print(f"load average at the start {_load()}; measuring {a.root}")
    for r in startup_rows(a.repeats, root=a.root.resolve(), with_run=a.run):
        t = r["time"]
        wall = f"{t['median_s'] * 1e3:8.1f} ms (min {t['min_s'] * 1e3:.1f}, max {t['max_s'] * 1e3:.1f})" if t else \
            " " * 8
        print(f"  {r['case']:<48} {wall}  {r['extra']}")
    print(f"load average at the end {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
