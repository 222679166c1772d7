"""Kinematics of a fixed design: drives, assembly, sweeps, branches and circuits, sensitivities."""
