"""Output sets of every ``--out`` command (run, analyze, tune, explore, homotopy, sensitivity,
montecarlo): readers see the previous complete set or the new one, never a mix.

Design: ``DIR`` (``--out``) is a symbolic link to ``DIR.sets/<id>``, one folder per complete set. A
run writes its files into a staging folder ``DIR.sets/.stage-<pid>-<random>``, adds ``manifest.json``
(every file with its size and SHA-256) last, renames the staging folder to ``DIR.sets/<id>`` and
then replaces the link ``DIR`` by a new one with a single ``os.replace`` — rename(2) of a link is
atomic, so at every instant ``DIR`` names exactly one complete set. The previous set is removed
after the swap, so files a previous run wrote and this one did not (``coupler_path.png`` of another
spec, ``result.failed.json``) are gone with it.

Why a link and not a manifest in a real folder: with a manifest, the folder itself would hold a mix
after a kill (only readers that check the manifest see a consistent set), and stale files would
still have to be deleted one by one. Why not exchanging two real folders: ``renameat2
(RENAME_EXCHANGE)`` is Linux-only and not reachable from the standard library. The cost of the
link: ``DIR`` is a symlink (``ls DIR/``, ``open("DIR/model.xml")`` and relative paths work as
before; ``cd DIR`` keeps a shell in the set it entered).

Other guarantees:

* Every exit path cleans up: an exception, Ctrl-C or SIGTERM (raised as an exception by
  :mod:`natsynth.errorpath`) removes the staging folder; the commit and the cleanup run with SIGINT
  and SIGTERM held, so a signal cannot cut them in half. kill -9 cannot be caught: the next run
  over ``DIR`` sweeps staging folders whose owning pid is gone, sets the link does not point to
  (a kill between the rename and the swap, or before the old set was removed) and stray links.
* Concurrent runs over one ``DIR``: the commit and the sweep hold an ``flock`` on
  ``DIR.sets/.lock``; the last commit wins, each set stays complete.
* A folder ``DIR`` that already exists as a real folder (outputs of an older natsynth) is adopted
  as the previous set if it holds only files natsynth writes; a folder holding anything else is
  refused (``--out ~`` must never delete a home folder).
* ``carry_previous=True`` (a failed synthesis: only ``result.failed.json`` is new) starts the new
  set with hard links (or copies) of the previous set's files, so the previous good result stays.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import secrets
import shutil
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from natsynth.base import files
from natsynth.errorpath import signals_deferred
from natsynth.errors import CLIError
from natsynth.output_files import atomic_write_text

try:  # POSIX only; elsewhere an output set is refused in one line (see require_posix)
    import fcntl
except ImportError:  # pragma: no cover — Windows
    fcntl = None  # type: ignore[assignment]

MANIFEST = "manifest.json"
MARKER = ".natsynth-output-sets"
LOCK_WAIT_S = 30.0
# what a natsynth command leaves in an output folder: a real folder holding only these (the output
# of an older natsynth, which wrote folders file by file) may be adopted as the previous set
_OURS = re.compile(r"^(result(\.\w+)?\.json|model(_\w+)?\.xml|validation\.json|manifest\.json|curves_\w+\.csv(\.json)?|"
                   r"golden_\w+\.csv(\.json)?|(coupler_path|output_angles|suspension_curves|curves)\.png|"
                   r"report\.html|motion\.gif|structural_error\.png|tune\.png|"
                   r"(solutions|discovery|sensitivity|montecarlo|failed_samples|steer_\w+|roll_solver)\.csv(\.json)?|"
                   r"(summary|run|homotopy|agreement|tune)\.json|start_set\.npz|(atlas|montecarlo)\.png|"
                   r"sensitivity_\w+\.png|hardpoints(\.failed)?\.toml|proofs|analysis|"
                   r"\.natsynth-run-\w+|\..+\.tmp)$")
# the names natsynth itself makes in a set store; nothing else there is ever removed
_SET_NAME = re.compile(r"^\d{8}T\d{6}Z-\d+-[0-9a-f]+(-adopted)?$")
# the sets whose staging folder this process opened and has neither committed nor discarded, with
# the pid that opened it (a forked child inherits the dict, and must never remove its parent's folder)
_OPEN: dict[OutputSet, int] = {}


def discard_unfinished() -> None:
    """Discard every set this process still has open. The entry
    points call it last (cli_synthesize.main, api.run): a signal whose handler runs at the first
    instruction of ``OutputSet.__exit__``, before its ``try``, skips both the commit and the cleanup
    (Python checks for pending signals on entering any function), and the folder would stay until
    the next run."""
    with signals_deferred():
        for oset, pid in list(_OPEN.items()):
            if pid == os.getpid():
                oset.discard()  # removes it from _OPEN
            _OPEN.pop(oset, None)


def store_of(out: str | os.PathLike) -> Path:
    """The folder that holds the sets of ``out``: ``<out>.sets`` beside it."""
    p = Path(os.path.abspath(out))
    return p.with_name(p.name + ".sets")


def current_set(out: str | os.PathLike) -> Path | None:
    """The set ``out`` shows now (a folder of ``store_of(out)``), or None if ``out`` is no set link."""
    p = Path(os.path.abspath(out))
    if not p.is_symlink():
        return None
    target = os.readlink(p)
    head, name = os.path.split(target.rstrip("/"))
    if os.path.basename(head) != store_of(p).name or not name or name.startswith("."):
        return None
    return store_of(p) / name


def read_manifest(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The manifest of a set (``DIR`` or a set folder), or None if it has none."""
    try:
        return json.loads(files.read_text(Path(folder) / MANIFEST))
    except (files.FileRefused, ValueError, RecursionError):
        return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def require_posix(out: str | os.PathLike, platform: str = os.name) -> None:
    """Output sets swap a symbolic link and lock with ``flock``: both POSIX. Elsewhere (Windows) the
    run is refused in one line before anything is written, rather than half-working."""
    if platform != "posix" or fcntl is None:
        raise CLIError(f"{out}: --out: output sets need a POSIX system (symbolic links and flock); "
                       f"this is {platform!r}")


def _within(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def store_holding(path: str | os.PathLike) -> Path | None:
    """The set store (a folder with natsynth's marker) that ``path`` is or lies inside, or None.
    The last component is not resolved: ``DIR``, a link into ``DIR.sets``, is not inside it."""
    a = Path(os.path.abspath(path))
    p = Path(os.path.realpath(a.parent)) / a.name
    for folder in (p, *p.parents):
        if (folder / MARKER).is_file():
            return folder
    return None


def check_out(out: str | os.PathLike, *, inputs: Iterable[str | os.PathLike | None] = (),
              option: str = "--out") -> Path:
    """Every refusal of an output set's ``--out``, in one line (exit 2), before anything is read
    long or written: unusable (natsynth.output_files.check_output_path); is, holds or lies inside an input, or
    its set store would hold one (the commit replaces ``out`` and the sweep clears the store); is
    or lies inside a set store (the next run over that store would sweep it); is the working
    directory's own set or holds the working directory (``cd out; natsynth run spec --out .``:
    the swap would pull the shell's folder away); and whatever OutputSet.check refuses."""
    from natsynth.output_files import check_output_path

    given = [Path(i) for i in inputs if i is not None]
    p = check_output_path(out, kind="dir", inputs=given, option=option)
    a = Path(os.path.abspath(p))
    here = os.path.join(os.path.realpath(a.parent), a.name)  # where DIR itself is (a link is not followed)
    real, store = os.path.realpath(p), os.path.realpath(store_of(p))

    def bad(problem: str) -> CLIError:
        return CLIError(f"{out}: {option}: {problem}")

    for q in given:
        rq = os.path.realpath(q)
        if _within(here, rq):
            raise bad(f"lies inside the input {q}; the output set would be written into it")
        if _within(rq, store):
            raise bad(f"its set store {store_of(p)} holds the input {q}; give another --out")
    held = store_holding(p)
    if held is not None:
        raise bad(f"is inside the output-set store {held} of another run (which removes what it did not "
                  "write); give a folder outside it")
    cwd = os.path.realpath(os.getcwd())
    if _within(cwd, real) or _within(cwd, store):
        raise bad(f"holds the working directory {cwd}; the new set would replace the folder this "
                  "command runs in (give a folder outside it)")
    _probe(a.parent, bad)
    OutputSet(p).check()
    return p


def _probe(parent: Path, bad) -> None:
    """A file made and removed where the set store will go: permission bits say little for root
    (and nothing on /proc), so the folder is tried before any work starts."""
    import tempfile

    anc = parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    try:
        fd, probe = tempfile.mkstemp(prefix=".natsynth-probe-", dir=anc)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise bad(f"cannot write in {anc} ({e.strerror or e})") from None


class OutputSet:
    """``with OutputSet(DIR) as s:`` write files into ``s.path``; on a normal exit they become the
    set ``DIR`` shows, in one swap; on any exception (a signal included) nothing changes.

    ``info`` goes into the manifest (e.g. the spec and the run's verdict). ``commit()`` may be
    called early; after it the ``with`` only cleans up.
    """

    def __init__(self, out: str | os.PathLike, *, carry_previous: bool = False,
                 info: dict[str, Any] | None = None) -> None:
        require_posix(out)
        self.out = Path(os.path.abspath(out))
        self.store = store_of(self.out)
        self.carry_previous = carry_previous
        self.info = dict(info or {})
        self.path: Path | None = None  # the staging folder, while open
        self.committed: Path | None = None

    # -- checks and housekeeping ------------------------------------------------------------------
    def _adoptable(self) -> bool:
        """A real folder at ``out``: True if it holds only what an older ``run`` wrote (adopt it as
        the previous set); raises if it holds anything else (deleting it would lose user files)."""
        if not self.out.is_dir() or self.out.is_symlink():
            return False
        foreign = sorted(n for n in os.listdir(self.out) if not _OURS.match(n))
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise CLIError(f"{self.out}: --out: a folder holding files natsynth did not write ({shown}); "
                           "give a new or empty folder (a run replaces the whole folder)")
        return True

    def check(self) -> None:
        """Refuse an ``out`` whose set cannot be swapped in, before any work starts."""
        if self.out.is_symlink() and current_set(self.out) is None:
            raise CLIError(f"{self.out}: --out: a symbolic link natsynth did not make; give its target "
                           "or a new folder")
        if self.out.exists() and not self.out.is_dir():
            raise CLIError(f"{self.out}: --out: exists and is not a folder")
        self._adoptable()
        if self.store.exists() and not (self.store / MARKER).exists():
            raise CLIError(f"{self.store}: --out: exists but does not hold natsynth output sets; "
                           "move it away or choose another --out")

    @contextlib.contextmanager
    def _locked(self):
        self.store.mkdir(parents=True, exist_ok=True)
        marker = self.store / MARKER
        if not marker.exists():
            atomic_write_text(marker, f"Output sets of {self.out.name} (natsynth): {self.out.name} links "
                                      "to the current one; the others are removed by the next run.\n")
        with open(self.store / ".lock", "a+") as fh:
            # polled, not blocking, and taken before signals are held: a run stopped while holding
            # the lock (kill -STOP) must not make this one deaf to Ctrl-C or wait forever
            deadline = time.monotonic() + LOCK_WAIT_S
            while True:
                try:
                    fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise CLIError(f"{self.store}: --out: another natsynth run has held its lock for "
                                       f"{LOCK_WAIT_S:g} s; is it stopped?") from None
                    time.sleep(0.05)
            try:
                yield
            finally:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)

    def sweep(self) -> list[str]:
        """Remove what killed runs left: staging folders of dead pids, sets ``out`` does not show,
        stray links. Call with the lock held. Returns the names removed."""
        if not os.path.lexists(self.out):
            self._recover()
        keep = current_set(self.out)
        removed = []
        for entry in os.scandir(self.store):
            name = entry.name
            if name in (MARKER, ".lock") or (self.path is not None and name == self.path.name):
                continue
            m = re.match(r"^\.stage-(\d+)-", name)
            if m and _pid_alive(int(m.group(1))):
                continue  # another run, still writing
            if not name.startswith(".") and keep is not None and name == keep.name:
                continue
            if not m and name.startswith(".") and not name.startswith(".link-"):
                continue  # a temp file of a write in progress (atomic_write_text's own)
            if not (m or name.startswith(".link-") or _SET_NAME.match(name)):
                continue  # not a name natsynth makes here: someone else's, never deleted
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
            removed.append(name)
        return removed

    def _recover(self) -> None:
        """A kill between moving an adopted real folder away and swapping the link in leaves no
        ``out`` at all: show the newest complete set again (the new one, which was committed), else
        the adopted one. Without an adopted folder a missing ``out`` was removed by the user, and its
        sets go with it."""
        names = sorted(n for n in os.listdir(self.store) if not n.startswith(".") and (self.store / n).is_dir())
        if not any(n.endswith("-adopted") for n in names):
            return
        complete = [n for n in names if read_manifest(self.store / n) is not None]
        pick = (complete or names)[-1]
        link = self.store / f".link-{secrets.token_hex(4)}"
        os.symlink(os.path.join(self.store.name, pick), link)
        os.replace(link, self.out)

    # -- the set ------------------------------------------------------------------------------------
    def __enter__(self) -> OutputSet:
        self.check()
        try:  # no __exit__ runs if __enter__ raises (a signal arriving here too): clean up ourselves
            with self._locked(), signals_deferred():
                self.sweep()
                self.path = self.store / f".stage-{os.getpid()}-{secrets.token_hex(4)}"
                _OPEN[self] = os.getpid()
                self.path.mkdir()
            if self.carry_previous:
                self._carry()
        except BaseException:
            self.discard()
            raise
        return self

    def _carry(self) -> None:
        """Start from the previous set's files: hard links (sets are never changed in place, so a
        link is as good as a copy), copies where links are impossible."""
        prev = self.out if self.out.is_dir() else None
        for f in sorted(prev.iterdir()) if prev is not None else []:
            if f.is_file() and f.name != MANIFEST and not f.name.startswith("."):
                try:
                    os.link(f, self.path / f.name)
                except OSError:
                    shutil.copy2(f, self.path / f.name)
        self.info.setdefault("carried_over_from", (read_manifest(self.out) or {}).get("id"))

    def commit(self) -> Path:
        """Manifest last, rename the staging folder to a set, swap the link, remove the previous set."""
        if self.path is None:
            raise RuntimeError("OutputSet.commit outside its with-block")
        set_id = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) + f"-{os.getpid()}-{secrets.token_hex(3)}"
        files = {}
        for f in sorted(self.path.rglob("*")):
            if f.is_file():
                files[str(f.relative_to(self.path))] = {"bytes": f.stat().st_size, "sha256": _sha256(f)}
        atomic_write_text(self.path / MANIFEST, json.dumps(
            {"natsynth_output_set": 1, "id": set_id, "created_utc": set_id[:16], "pid": os.getpid(),
             **self.info, "files": files}, indent=2) + "\n")
        _fsync_dir(self.path)
        final = self.store / set_id
        with self._locked(), signals_deferred():
            legacy = self._adoptable()
            os.rename(self.path, final)
            _OPEN.pop(self, None)
            self.path = None
            if legacy:  # a real folder from an older natsynth: becomes an ordinary old set first
                os.rename(self.out, self.store / f"{set_id}-adopted")
            elif self.out.is_dir() and not self.out.is_symlink():
                os.rmdir(self.out)  # empty
            link = self.store / f".link-{secrets.token_hex(4)}"
            os.symlink(os.path.join(self.store.name, set_id), link)
            os.replace(link, self.out)  # the swap: one atomic rename
            _fsync_dir(self.out.parent)
            self.committed = final
            self.sweep()  # the previous set, and anything a killed run left
        return final

    def discard(self) -> None:
        if self.path is not None:
            with signals_deferred():
                shutil.rmtree(self.path, ignore_errors=True)
                _OPEN.pop(self, None)
                self.path = None

    def __exit__(self, exc_type, _exc, _tb) -> None:
        try:
            if exc_type is None and self.committed is None:
                self.commit()
        finally:
            self.discard()
