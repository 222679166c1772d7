"""natsynth benchmarks (run: python3 benchmarks/run.py)."""
