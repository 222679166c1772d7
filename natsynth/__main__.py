"""``python -m natsynth``: the same command as ``natsynth``."""

import sys

from natsynth.cli import main

if __name__ == "__main__":
    sys.exit(main())
