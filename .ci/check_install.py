"""Checks of an installed natsynth wheel, run by .ci/run from a folder outside the checkout.

``check_install.py OUT before``: natsynth and its libraries import from site-packages under the one
``natsynth`` namespace, every installed file matches the wheel's RECORD, and ``OUT/result.json``
carries natsynth's version. ``check_install.py OUT after`` (once configobj is installed beside it):
the same, and the top-level ``validate`` is configobj's, not ours.
"""

import base64
import hashlib
import importlib
import importlib.metadata as md
import json
import sys
from pathlib import Path


def fail(msg: str) -> None:
    print(f"check_install: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main(out: str, phase: str) -> None:
    import natsynth

    dist = md.distribution("natsynth")
    if dist.version != natsynth.__version__:
        fail(f"metadata version {dist.version} != natsynth.__version__ {natsynth.__version__}")
    site = Path(str(dist.locate_file(""))).resolve()
    for name in ("natsynth.synth", "natsynth.mjcf_export", "natsynth.validate", "natsynth.examples"):
        f = Path(importlib.import_module(name).__file__).resolve()
        if site not in f.parents:
            fail(f"{name} imported from {f}, not from the installed wheel in {site}")
    checked = 0
    for f in dist.files or []:
        if f.hash is None:
            continue
        data = Path(str(dist.locate_file(f))).read_bytes()
        digest = base64.urlsafe_b64encode(hashlib.new(f.hash.mode, data).digest()).rstrip(b"=").decode()
        if digest != f.hash.value:
            fail(f"{f} differs from the wheel's RECORD")
        checked += 1
    top = [n for n in (dist.read_text("top_level.txt") or "").split() if n]
    if top and top != ["natsynth"]:
        fail(f"the wheel installs top-level names {top}, expected only natsynth")
    version = json.loads((Path(out) / "result.json").read_text())["provenance"]["natsynth"]
    if version != natsynth.__version__:
        fail(f"{out}/result.json says natsynth {version}, installed is {natsynth.__version__}")
    if phase == "after":
        import validate  # configobj's top-level module

        if site / "natsynth" in Path(validate.__file__).resolve().parents:
            fail("top-level `validate` is natsynth's")
    print(f"check_install: {phase}: {checked} installed files match RECORD; top-level names {top or ['natsynth']}; "
          f"result.json from natsynth {version}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
