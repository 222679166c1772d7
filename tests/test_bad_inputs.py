"""Bad models, golden CSVs and result files through the real CLI, one subprocess per case.

Each corpus folder (tests/bad_models, tests/bad_goldens, tests/bad_results) lists its files in
EXPECTED.toml with the exit status and a text the output must contain. Every case must end with
the right status, no traceback, at most one line on stderr (exactly one ``natsynth: error: ...``
line for bad input, exit 2) and within 20 s. Special files (FIFO, /dev/zero, a folder, a sparse
file above the size cap, a symlink loop, an unwritable output) are made here in tmp folders.

Every case runs on a copy of its file in a tmp folder, so a regression that wrote its output over
its input could not damage the corpus. The CLI spends ~1 s in imports, so a fresh interpreter per
case would make ~120 cases cost minutes on a shared 2-core machine: every case runs in its own
process forked from a server that did those imports once (tests/cli_forkserver.py: fd-level
stdout/stderr, exit status, CPU time and memory of that process), and the cases in ``REAL`` (one
or more per class) also run as a fresh ``python -m natsynth.cli`` to prove the real entry point.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GOOD_MODEL = "tests/golden/five_link_original.xml"
GOOD_GOLDEN = "tests/golden/five_link_original.csv"
CPU_LIMIT_S = 20          # the bound of issue 9 for any bad input, as CPU time (the machine may be shared)
MEMORY_LIMIT = 4 * 2**30  # bytes, peak resident size
WALL_LIMIT_S = 120        # only a hang guard: wall time depends on the load of a shared machine
CORPORA = {"bad_models": 25, "bad_goldens": 30, "bad_results": 40}   # minimum sizes (files in EXPECTED)


#: Cases also run in a fresh interpreter (the console-script path, imports included).
REAL = {("bad_models", "truncated.xml"), ("bad_models", "site_nan_pos.xml"), ("bad_models", "<fifo bad_models>"),
        ("bad_goldens", "semicolons.csv"), ("bad_goldens", "only_abscissa.csv"), ("bad_goldens", "tol_nan.csv"),
        ("bad_results", "converged_yes.json"), ("bad_results", "outcome_not_solved.json"),
        ("bad_results", "</dev/zero bad_results>")}


@dataclass
class Case:
    corpus: str
    name: str
    argv: list[str]
    code: int
    says: str


@dataclass
class Outcome:
    rc: int | None
    out: str
    err: str
    cpu_s: float = 0.0
    max_rss: int = 0


def _load(corpus: str) -> dict:
    return tomllib.loads((ROOT / "tests" / corpus / "EXPECTED.toml").read_text(encoding="utf-8"))


def _argv(corpus: str, path: str, want: dict, tmp: Path) -> list[str]:
    def sub(a: str) -> str:
        return a.replace("{self}", path).replace("{tmp}", str(tmp))
    args = [sub(a) for a in want.get("args", [])]
    if corpus == "bad_models":
        return ["validate", path, *args]
    if corpus == "bad_goldens":
        return ["regress", sub(want.get("model", GOOD_MODEL)), path, *args]
    return ["export", path, *(args or ["-o", str(tmp / "out.xml")])]


def _cases(tmp: Path) -> list[Case]:
    cases = []
    for corpus in CORPORA:
        for name, want in _load(corpus).items():
            d = tmp / corpus / name.replace(".", "_")
            d.mkdir(parents=True)
            copy = d / name
            shutil.copyfile(ROOT / "tests" / corpus / name, copy)
            cases.append(Case(corpus, name, _argv(corpus, str(copy), want, d), want["code"], want["says"]))
    # special files, made here: the reader must refuse them by type or size before reading a byte
    sp = tmp / "special"
    sp.mkdir()
    fifo = sp / "fifo"
    os.mkfifo(fifo)
    (sp / "folder").mkdir()
    (sp / "loop").symlink_to(sp / "loop")
    for cap_mib, corpus in ((64, "bad_models"), (16, "bad_goldens"), (16, "bad_results")):
        huge = sp / f"huge_{corpus}"
        with open(huge, "wb") as f:
            f.truncate((cap_mib + 1) * 2**20)       # sparse: no disk, no time
        mk = {"bad_models": lambda p: ["validate", p], "bad_goldens": lambda p: ["regress", GOOD_MODEL, p],
              "bad_results": lambda p: ["export", p, "-o", str(sp / "out.xml")]}[corpus]
        cases += [Case(corpus, f"<fifo {corpus}>", mk(str(fifo)), 2, "not a regular file"),
                  Case(corpus, f"</dev/zero {corpus}>", mk("/dev/zero"), 2, "not a regular file"),
                  Case(corpus, f"<folder {corpus}>", mk(str(sp / "folder")), 2, "is a directory"),
                  Case(corpus, f"<symlink loop {corpus}>", mk(str(sp / "loop")), 2, "cannot open"),
                  Case(corpus, f"<huge {corpus}>", mk(str(huge)), 2, f"more than the {cap_mib} MiB")]
    cases += [Case("bad_models", "<-o a folder>", ["validate", GOOD_MODEL, "-o", str(sp / "folder")], 2,
                   "-o: is an existing folder"),
              Case("bad_models", "<--csv in /proc>", ["validate", GOOD_MODEL, "--csv", "/proc/natsynth.csv"], 2,
                   "--csv: cannot write"),
              Case("bad_goldens", "<golden is /dev/null>", ["regress", GOOD_MODEL, "/dev/null"], 2,
                   "not a regular file")]
    return cases


def _run_fresh(case: Case) -> Outcome:
    """One case as a fresh ``python -m natsynth.cli``; ``os.wait4`` gives its CPU time and memory."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen([sys.executable, "-m", "natsynth.cli", *case.argv], cwd=ROOT, stdout=out,
                             stderr=err, stdin=subprocess.DEVNULL, text=True)
        deadline = time.monotonic() + WALL_LIMIT_S
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                p.kill()
                pid, status, ru = os.wait4(p.pid, 0)
                status = None
                break
            time.sleep(0.02)
        p.returncode = 0          # reaped by wait4: stop Popen from waiting for it again
        out.seek(0)
        err.seek(0)
        rc = None if status is None else os.waitstatus_to_exitcode(status)
        return Outcome(rc, out.read(), err.read(), ru.ru_utime + ru.ru_stime, ru.ru_maxrss * 1024)


def _run_forked(cases: list[Case]) -> list[Outcome]:
    job = json.dumps({"wall_limit_s": WALL_LIMIT_S, "cases": [{"argv": c.argv} for c in cases]})
    p = subprocess.run([sys.executable, str(ROOT / "tests" / "cli_forkserver.py")], input=job, cwd=ROOT,
                       capture_output=True, text=True, timeout=WALL_LIMIT_S * 4)
    assert p.returncode == 0, p.stderr
    return [Outcome(r["rc"], r["out"], r["err"], r["cpu_s"], r["max_rss"]) for r in json.loads(p.stdout)]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict[tuple[str, str], tuple[Case, Outcome]]:
    tmp = tmp_path_factory.mktemp("bad_inputs")
    spec = ROOT / "examples" / "fourbar_path.toml"
    before = spec.read_bytes()
    cases = _cases(tmp)
    real = [c for c in cases if (c.corpus, c.name) in REAL]
    assert len(real) == len(REAL)
    try:
        # two fork servers (half the cases each) and the fresh interpreters, side by side
        with ThreadPoolExecutor(max_workers=3) as pool:
            halves = [pool.submit(_run_forked, cases[k::2]) for k in (0, 1)]
            fresh = list(pool.map(_run_fresh, real))
            forked = [None] * len(cases)
            for k, h in enumerate(halves):
                forked[k::2] = h.result()
    finally:
        if spec.read_bytes() != before:           # a case that wrote over its spec: undo, then fail
            spec.write_bytes(before)
            pytest.fail("a bad-results case overwrote examples/fourbar_path.toml")
    out = {(c.corpus, c.name): (c, [o]) for c, o in zip(cases, forked)}
    for c, o in zip(real, fresh):
        out[(c.corpus, c.name)][1].append(o)
    return out


def test_corpora_and_manifests_agree():
    for corpus, least in CORPORA.items():
        files = {p.name for p in (ROOT / "tests" / corpus).iterdir()} - {"EXPECTED.toml"}
        want = _load(corpus)
        assert files == set(want), f"{corpus}: every file needs an EXPECTED.toml entry and vice versa"
        assert len(files) >= least, corpus
        for name, w in want.items():
            assert set(w) <= {"code", "says", "args", "model"} and w["code"] in (0, 1, 2) and w["says"], name


SPECIAL = ("fifo", "/dev/zero", "folder", "symlink loop", "huge")


def _ids() -> list[tuple[str, str]]:
    ids = [(c, n) for c in CORPORA for n in _load(c)]
    ids += [(c, f"<{k} {c}>") for c in CORPORA for k in SPECIAL]
    return ids + [("bad_models", "<-o a folder>"), ("bad_models", "<--csv in /proc>"),
                  ("bad_goldens", "<golden is /dev/null>")]


@pytest.mark.parametrize("key", _ids(), ids=lambda k: f"{k[0]}/{k[1]}")
def test_bad_input(outcomes, key):
    case, runs = outcomes[key]
    for o in runs:
        _check(case, o)


def _check(case: Case, o: Outcome) -> None:
    cmd = "natsynth " + " ".join(case.argv)
    assert o.rc is not None, f"{cmd}: no answer within {WALL_LIMIT_S} s"
    assert o.cpu_s < CPU_LIMIT_S and o.max_rss < MEMORY_LIMIT, f"{cmd}: {o.cpu_s:.1f} s CPU, {o.max_rss} bytes"
    assert "Traceback" not in o.out + o.err, f"{cmd}:\n{o.err}"
    assert o.rc == case.code, f"{cmd}: exit {o.rc}, expected {case.code}\n{o.out}\n{o.err}"
    lines = o.err.splitlines()
    if case.code == 2:
        assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), f"{cmd}: stderr {o.err!r}"
        assert case.says in lines[0], f"{cmd}: {lines[0]!r} lacks {case.says!r}"
    else:
        assert len(lines) <= 1, f"{cmd}: stderr is not one line: {o.err!r}"
        assert case.says in o.out + o.err, f"{cmd}: output lacks {case.says!r}\n{o.out}\n{o.err}"
    if case.code == 1:
        assert lines, f"{cmd}: a failed verdict says so on stderr too"
