"""natsynth — the composition layer: synthesize (synth) → export (mjcf_export) → prove (validate).

This package is the only place that imports all three; ``validate`` never imports ``synth``.
"""

__version__ = "0.1.0"
