"""``python -m natsynth``: the same command as ``natsynth``."""

from natsynth.cli import console

if __name__ == "__main__":
    console()
