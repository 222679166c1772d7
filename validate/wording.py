"""Drive values and stations as a sweep's messages print them: in the units people read.

A crank's drive is printed in degrees, a slide's in the file's length unit (mm when it states one,
its own numbers when it states none), never in radians: "not settled at drive 1.3176" said nothing
to someone who wrote the range in degrees.
"""

from __future__ import annotations

import math

import numpy as np

from .model import output_lengths


class DriveText:
    """Formats drive values of one drive (``kind`` hinge/slide) of a file in ``length_unit``."""

    def __init__(self, kind: str, length_unit: str) -> None:
        self.hinge = kind == "hinge"
        self.factor, self.unit = output_lengths(length_unit)

    def value(self, v: float) -> str:
        """``75.5225°`` for a hinge, ``668.661 mm`` (or the bare number for no stated unit) for a slide."""
        if self.hinge:
            return f"{math.degrees(v):.6g}°"
        return f"{v * self.factor:.6g} {self.unit}" if self.unit != "u" else f"{v:.6g}"

    def points(self, a: int, b: int, vals: np.ndarray) -> str:
        """``point 3 (drive 12°)`` or ``points 3-7 (drive 12° to 20°)``."""
        if a == b:
            return f"point {a} (drive {self.value(vals[a])})"
        return f"points {a}-{b} (drive {self.value(vals[a])} to {self.value(vals[b])})"

    def limit(self, lim: float, beyond: list[int], vals: np.ndarray) -> str:
        """The one line of a limit position the walk met, with the stations it left unreached."""
        where = self.value(lim)
        if not beyond:
            return (f"the input range contains a limit position at {where}: the approach from the reference "
                    "pose to the first station cannot pass it")
        a, b = min(beyond), max(beyond)
        what = (f"station {a} ({self.value(vals[a])})" if a == b else
                f"{len(beyond)} stations ({self.value(vals[a])} to {self.value(vals[b])})")
        return (f"the input range contains a limit position at {where}: {what} beyond it not reached "
                "(left out of the curves)")


__all__ = ["DriveText"]
