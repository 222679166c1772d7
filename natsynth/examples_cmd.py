"""``natsynth examples``: list the bundled specs, or copy them into a folder of the user's.

The examples ship inside the package (``natsynth.examples``), so the README's commands work from a
wheel install outside any checkout: ``natsynth examples --copy ex`` then ``natsynth run
ex/five_link_motion.toml``. A copy never overwrites: a file already at a destination is refused
before anything is written.
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

from natsynth.errors import CLIError


def examples_root() -> Path:
    """The folder of the bundled specs (the checkout's ``examples/`` or the installed copy)."""
    path = Path(str(resources.files("natsynth.examples")))
    if not path.is_dir():  # a zip import or a broken install
        raise CLIError(f"{path}: the bundled examples are not a folder on disk in this installation", 3)
    return path


def bundled() -> list[tuple[str, str]]:
    """(relative path, first comment line) of every bundled spec, sorted."""
    root = examples_root()
    out = []
    for f in sorted(root.rglob("*.toml")):
        first = next((ln.lstrip("# ").strip() for ln in f.read_text(encoding="utf-8").splitlines()
                      if ln.startswith("#")), "")
        out.append((f.relative_to(root).as_posix(), first))
    return out


def cmd_examples(args) -> int:
    files = bundled()
    if args.copy is None:
        w = max(len(name) for name, _ in files)
        for name, what in files:
            print(f"{name:<{w}}  {what}")
        print(f"{len(files)} examples in {examples_root()}; copy them with: natsynth examples --copy DIR")
        return 0
    dest = Path(args.copy)
    if dest.exists() and not dest.is_dir():
        raise CLIError(f"{dest}: --copy: exists and is not a folder")
    clash = [name for name, _ in files if (dest / name).exists() or (dest / name).is_symlink()]
    if clash:
        raise CLIError(f"{dest / clash[0]}: --copy: already exists ({len(clash)} of {len(files)} "
                       "examples are there); nothing was copied, nothing is overwritten")
    root = examples_root()
    try:
        for name, _ in files:
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / name, dest / name)
    except OSError as e:
        raise CLIError(f"{dest}: --copy: cannot write: {e.strerror or e}") from None
    print(f"copied {len(files)} examples to {dest}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("examples", help="list the bundled example specs, or copy them to a folder")
    p.add_argument("--copy", metavar="DIR",
                   help="copy every bundled spec (with its subfolders) into DIR; refuses to overwrite")
    p.set_defaults(func=cmd_examples)
