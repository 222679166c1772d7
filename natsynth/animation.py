"""``motion.gif``: the mechanism moving through MuJoCo's sweep, its precision points marked.

Drawn from the site positions MuJoCo measured at each station (the sweep the verdict rests on),
with Pillow's ImageDraw rather than matplotlib or an OpenGL renderer: a frame costs about a
millisecond and needs no display, GL library or pyplot start-up, so every run can afford one.
A planar mechanism is drawn in its x-y plane; a spatial one in the plane of its two widest
coordinates (a suspension corner: the front view y-z).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from natsynth.output_files import atomic_write_bytes
from natsynth.synth.core.batch import sorted_unique

MAX_FRAMES = 60
SIZE = (560, 420)
COLOURS = ((31, 119, 180), (44, 160, 44), (148, 103, 189), (255, 127, 14), (140, 86, 75), (23, 190, 207))


def _projection(paths: Mapping[str, np.ndarray]) -> tuple[int, int]:
    """The two coordinates drawn: x, y for a planar model, else the two of widest extent."""
    allp = np.concatenate([np.asarray(p, float).reshape(-1, np.asarray(p).shape[-1]) for p in paths.values()])
    if allp.shape[1] == 2 or np.ptp(allp[:, 2]) == 0:
        return 0, 1
    a, b = sorted(np.argsort(np.ptp(allp, axis=0))[-2:])
    return int(a), int(b)


def write_gif(path: Path, paths: Mapping[str, np.ndarray], bodies: Sequence[Sequence[str]],
              targets: Sequence[np.ndarray], captions: Sequence[str]) -> int:
    """``paths[point]``: (K, 2|3) positions per station; ``bodies``: the points of each body, drawn
    joined; ``targets``: the precision points' positions (marked in every frame); ``captions``: one
    line per station (the drive value). Returns the number of frames written."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=13)

    K = len(captions)
    ix, iy = _projection(paths)
    pts = np.concatenate([np.asarray(p, float)[:, [ix, iy]] for p in paths.values()]
                         + ([np.asarray(targets, float)[:, [ix, iy]]] if len(targets) else []))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    w, h = SIZE
    scale = 0.86 * min(w, h - 30) / span
    mid = (lo + hi) / 2

    def px(p: np.ndarray) -> np.ndarray:   # (..., 2|3) positions -> (..., 2) pixels, y down
        p = np.asarray(p, float)
        return np.stack([w / 2 + (p[..., ix] - mid[0]) * scale, (h + 24) / 2 - (p[..., iy] - mid[1]) * scale], -1)

    # drawn straight into a paletted image (white, black, the body colours): converting RGB frames
    # with an adaptive palette cost 13 ms a frame, drawing with palette indices nothing; the
    # targets go on a base image once, and every pixel position is computed once for all stations
    palette = [255, 255, 255, 0, 0, 0, *[v for c in COLOURS for v in c]]
    white, black, first = 0, 1, 2
    base = Image.new("P", SIZE, white)
    base.putpalette(palette)
    for x, y in (px(np.asarray(targets, float)) if len(targets) else []):
        ImageDraw.Draw(base).regular_polygon((float(x), float(y), 7), 5, fill=black)
    pix = {n: px(p).tolist() for n, p in paths.items()}
    frames = []
    # np.unique's stations without its import of numpy.ma (~30 ms: this is drawn in the run's own process)
    for k in sorted_unique(np.linspace(0, K - 1, min(K, MAX_FRAMES)).round().astype(int)):
        im = base.copy()
        dr = ImageDraw.Draw(im)
        for b, names in enumerate(bodies):
            xy = [tuple(pix[n][k]) for n in names if n in pix]
            if len(xy) >= 2:
                dr.line(xy + ([xy[0]] if len(xy) > 2 else []), fill=first + b % len(COLOURS), width=4)
        for q in pix.values():
            x, y = q[k]
            dr.ellipse((x - 3, y - 3, x + 3, y + 3), outline=black, fill=white)
        dr.text((8, 6), captions[k], fill=black, font=font)
        frames.append(im)
    atomic_write_bytes(path, gif_bytes(frames))
    return len(frames)


def gif_bytes(frames: Sequence) -> bytes:
    """``frames`` (Pillow images) as one looping GIF, 80 ms a frame. Saved by the name's extension
    rather than ``format="GIF"``: a format by name makes Pillow load every common plugin first
    (BMP, JPEG, PPM, PNG and the decimal module under it: 10-40 ms of this process), the extension
    only the GIF plugin; the bytes are the same (tests/test_main_job_imports.py)."""
    import io

    buf = io.BytesIO()
    buf.name = "motion.gif"           # Pillow reads the format from it (and only the GIF plugin)
    frames[0].save(buf, save_all=True, append_images=list(frames[1:]), duration=80, loop=0, optimize=False)
    return buf.getvalue()
