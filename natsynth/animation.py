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

from natsynth.synth.io import atomic_write_bytes

MAX_FRAMES = 90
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

    def px(p: np.ndarray) -> tuple[float, float]:
        return (w / 2 + (p[ix] - mid[0]) * scale, (h + 24) / 2 - (p[iy] - mid[1]) * scale)

    frames = []
    for k in np.unique(np.linspace(0, K - 1, min(K, MAX_FRAMES)).round().astype(int)):
        im = Image.new("RGB", SIZE, "white")
        dr = ImageDraw.Draw(im)
        for t in targets:
            x, y = px(np.asarray(t, float))
            dr.regular_polygon((x, y, 7), 5, fill=(0, 0, 0))
        for b, names in enumerate(bodies):
            xy = [px(np.asarray(paths[n][k], float)) for n in names if n in paths]
            if len(xy) >= 2:
                dr.line(xy + ([xy[0]] if len(xy) > 2 else []), fill=COLOURS[b % len(COLOURS)], width=4)
        for p in paths.values():
            x, y = px(np.asarray(p[k], float))
            dr.ellipse((x - 3, y - 3, x + 3, y + 3), outline=(0, 0, 0), fill="white")
        dr.text((8, 6), captions[k], fill=(0, 0, 0), font=font)
        frames.append(im.convert("P", palette=Image.Palette.ADAPTIVE, colors=32))
    import io

    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:], duration=60, loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return len(frames)
