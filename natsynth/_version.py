"""The one version of natsynth: the build (pyproject's dynamic version), ``natsynth --version``, every
provenance and ``natsynth.__version__`` read it. A module of its own, so that the commands that
print it import nothing else of the package."""

__version__ = "0.1.0"
