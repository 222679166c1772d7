"""Test-wide settings. The machines are shared and noisy (2 cores): hypothesis judges its examples,
not their wall time, so its per-example deadline is off everywhere."""

from hypothesis import settings

settings.register_profile("natsynth", deadline=None)
settings.load_profile("natsynth")
