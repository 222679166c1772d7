"""Print the lowest or the newest MuJoCo release that pyproject.toml's dependency range admits."""

import re
import subprocess
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.version import Version


def main(which: str) -> None:
    deps = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    req = next(Requirement(d) for d in deps["dependencies"] if Requirement(d).name == "mujoco")
    listing = subprocess.run([sys.executable, "-m", "pip", "index", "versions", "mujoco"],
                             capture_output=True, text=True, check=True).stdout
    found = re.search(r"Available versions: (.*)", listing)
    versions = sorted(v for v in map(Version, found.group(1).split(", ")) if v in req.specifier)
    if not versions:
        sys.exit(f"no mujoco release satisfies {req.specifier}")
    print(versions[0] if which == "lowest" else versions[-1])


if __name__ == "__main__":
    main(sys.argv[1])
