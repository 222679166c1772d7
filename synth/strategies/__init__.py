"""Synthesis strategies beyond one least-squares solve: the motion-valid strategy and its continuation stages."""
