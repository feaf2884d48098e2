"""What the overview draws on top of the rendered station (pixels, never bodies).

:func:`draw` adds, in this order: the edges of the station's interior (the cut-away
walls' too) and the hatch opening (:data:`~cobot_envs.world.snapshot.HATCH_COLOUR`);
every cargo slot as a faint square on its rack; each robot's trail (its recent
positions) in its colour; the goals (rings, the robot's colour) and load targets
(gold squares); each robot's label (its index and, where the task has one, its phase)
on a tag of its colour; and the caption bar (task, phase, progress, simulated time).
:func:`with_panels` puts the camera panels (each robot camera's image with its
detections boxed) beside the overview. Text uses Pillow's default scalable font.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from cobot_envs.world.render import project
from cobot_envs.world.snapshot import (
    HATCH_COLOUR,
    TARGET_COLOUR,
    Panel,
    SceneSpec,
    SceneState,
    palette,
)

__all__ = ["draw", "overview_width", "project", "with_panels"]

_EDGE = (150, 160, 175)
_SLOT = (105, 112, 125)
_NEAR = 0.05


@lru_cache(maxsize=8)
def font(size: int) -> Any:
    """Pillow's default font at ``size`` pixels."""
    return ImageFont.load_default(size)


def _text_size(height: int) -> int:
    return max(10, int(round(height / 24)))


def bar_height(height: int) -> int:
    """Height (pixels) of the caption bar of a frame ``height`` pixels tall."""
    return int(_text_size(height) * 1.7)


def overview_width(width: int, height: int, panels: Sequence[Panel]) -> int:
    """Width of the overview in a frame of ``width`` that also shows ``panels`` (a third
    of the frame for them)."""
    return width if not panels else width - width // 3


def _pixels(view: Any, proj: Any, size: tuple[int, int], points: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    return project(view, proj, size[0], size[1], np.asarray(points, dtype=float).reshape(-1, 3))


def _polyline(d: ImageDraw.ImageDraw, pix: np.ndarray, depth: np.ndarray, colour: Sequence[int],
              width: int, closed: bool = False) -> None:
    if len(pix) < 2 or np.any(depth <= _NEAR):
        return
    pts = [tuple(p) for p in pix.tolist()]
    d.line(pts + (pts[:1] if closed else []), fill=tuple(colour), width=width)


def _edges(d: ImageDraw.ImageDraw, spec: SceneSpec, view: Any, proj: Any, size: tuple[int, int],
           w: int) -> None:
    (x0, y0, z0), (x1, y1, z1) = spec.interior
    for y, z in ((y0, z0), (y0, z1), (y1, z0), (y1, z1)):  # the long edges
        pix, depth = _pixels(view, proj, size, np.array([[x0, y, z], [x1, y, z]]))
        _polyline(d, pix, depth, _EDGE, w)
    for x in (x0, x1):  # the end rims
        ring = np.array([[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]])
        pix, depth = _pixels(view, proj, size, ring)
        _polyline(d, pix, depth, _EDGE, w, closed=True)
    hx, hw, hh = spec.hatch
    hatch = np.array([[hx, -hw / 2, -hh / 2], [hx, hw / 2, -hh / 2], [hx, hw / 2, hh / 2],
                      [hx, -hw / 2, hh / 2]])
    pix, depth = _pixels(view, proj, size, hatch)
    _polyline(d, pix, depth, HATCH_COLOUR, 2 * w, closed=True)


_CORNERS = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], dtype=float)


def _squares(d: ImageDraw.ImageDraw, centres: Sequence[Sequence[float]], half: float, view: Any,
             proj: Any, size: tuple[int, int], colour: Sequence[int], w: int) -> None:
    """Squares in the station's x-z plane (facing a rack) around ``centres``."""
    c = np.asarray(centres, dtype=float).reshape(-1, 1, 3)
    if not len(c):
        return
    pix, depth = _pixels(view, proj, size, (c + half * _CORNERS).reshape(-1, 3))
    for k in range(len(c)):
        _polyline(d, pix[4 * k:4 * k + 4], depth[4 * k:4 * k + 4], colour, w, closed=True)


def _tag(d: ImageDraw.ImageDraw, col: float, row: float, text: str, colour: Sequence[int],
         px: int, taken: list[tuple[float, float, float, float]]) -> None:
    """A label on a filled tag of ``colour`` centred above pixel (col, row), moved up past
    the tags already drawn (``taken``, updated)."""
    f = font(px)
    left, top, right, bottom = d.textbbox((0, 0), text, font=f)
    tw, th = right - left, bottom - top
    pad = max(2, px // 5)
    box_w, box_h = tw + 2 * pad, th + 2 * pad
    x0, y0 = col - box_w / 2, row - box_h
    for _ in range(len(taken)):
        hit = [t for t in taken if x0 < t[2] and t[0] < x0 + box_w and y0 < t[3] and t[1] < y0 + box_h]
        if not hit:
            break
        y0 = min(t[1] for t in hit) - box_h - 1
    taken.append((x0, y0, x0 + box_w, y0 + box_h))
    d.line((col, row, col, y0 + box_h), fill=tuple(colour), width=1)
    d.rectangle((x0, y0, x0 + box_w, y0 + box_h), fill=tuple(colour), outline=(20, 20, 20))
    ink = (0, 0, 0) if sum(colour) > 420 else (255, 255, 255)
    d.text((x0 + pad - left, y0 + pad - top), text, fill=ink, font=f)


def draw(img: np.ndarray, spec: SceneSpec, state: SceneState, view: Any, proj: Any, fov: float,
         trails: Sequence[np.ndarray] = ()) -> np.ndarray:
    """The overlays of ``state`` on the overview image ``img`` seen through ``view`` and
    ``proj`` (vertical field of view ``fov`` deg; see the module doc)."""
    h, w_px = img.shape[:2]
    size = (w_px, h)
    line = max(1, h // 240)
    pil = Image.fromarray(img)
    d = ImageDraw.Draw(pil)
    _edges(d, spec, view, proj, size, line)
    _squares(d, [p for _, p in spec.slots], 0.2, view, proj, size, _SLOT, line)
    for i, trail in enumerate(trails):
        pts = np.asarray(trail, dtype=float).reshape(-1, 3)
        if len(pts) >= 2:
            pix, depth = _pixels(view, proj, size, pts)
            _polyline(d, pix, depth, palette(i), max(2, h // 120))
    focal = 0.5 * h / np.tan(np.radians(fov) / 2)
    for m in state.markers:
        if m.shape == "square":
            _squares(d, [m.position], m.radius, view, proj, size, m.colour, 2 * line)
            continue
        (col, row), z = (a[0] for a in _pixels(view, proj, size, np.array([m.position])))
        if z > _NEAR:
            r = float(np.clip(focal * m.radius / z, 3.0, h / 6))
            d.ellipse((col - r, row - r, col + r, row + r), outline=tuple(m.colour), width=2 * line)
            d.ellipse((col - line, row - line, col + line, row + line), fill=tuple(m.colour))
    px = _text_size(h)
    n = spec.n_robots
    if n:
        heads = np.asarray(state.positions, dtype=float)[:n] + np.array([0.0, 0.0, 0.22])
        pix, depth = _pixels(view, proj, size, heads)
        taken: list[tuple[float, float, float, float]] = []
        for i in range(n):
            if depth[i] > _NEAR:
                text = state.labels[i] if i < len(state.labels) else str(i)
                _tag(d, pix[i][0], pix[i][1], text, palette(i), px, taken)
    caption = "   ".join(c for c in (state.caption, f"t = {state.time:.1f} s") if c)
    f = font(px)
    bar = bar_height(h)
    d.rectangle((0, 0, w_px, bar), fill=(12, 14, 18))
    d.text((px // 2, (bar - px) // 2), caption, fill=(240, 240, 240), font=f)
    return np.asarray(pil)


def with_panels(overview: np.ndarray, panels: Sequence[Panel], width: int) -> np.ndarray:
    """``overview`` with the camera ``panels`` stacked in a column on its right, each image
    scaled to fit, its detections boxed and labelled (a frame ``width`` pixels wide)."""
    if not panels:
        return overview
    h, ow = overview.shape[:2]
    col_w = width - ow
    out = Image.new("RGB", (width, h), (12, 14, 18))
    out.paste(Image.fromarray(overview), (0, 0))
    d = ImageDraw.Draw(out)
    px = _text_size(h)
    slot_h = h // len(panels)
    for k, panel in enumerate(panels):
        img = np.asarray(panel.image, dtype=np.uint8)
        ih, iw = img.shape[:2]
        scale = min((col_w - 8) / iw, (slot_h - 2 * px - 8) / ih)
        sw, sh = max(1, int(iw * scale)), max(1, int(ih * scale))
        x0, y0 = ow + (col_w - sw) // 2, k * slot_h + int(1.6 * px)
        out.paste(Image.fromarray(img).resize((sw, sh), Image.NEAREST), (x0, y0))
        d.text((ow + 6, k * slot_h + px // 4), panel.title, fill=(240, 240, 240), font=font(px))
        for det in panel.detections:
            bx0, by0, bx1, by1 = det.box
            box = (x0 + bx0 * scale, y0 + by0 * scale, x0 + bx1 * scale, y0 + by1 * scale)
            d.rectangle(box, outline=TARGET_COLOUR, width=2)
            small = font(max(9, px - 3))
            above = box[1] - small.size - 3  # the label above the box, inside when no room
            d.text((box[0], above if above >= y0 else box[1] + 2), det.label, fill=TARGET_COLOUR,
                   font=small)
    return np.asarray(out)
