"""Text overlays and panel composition on RGB frames, with Pillow's default font and numpy."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ballbeam_env.checks import positive_int

__all__ = ["draw_text", "format_overlay", "overlay_info", "side_by_side"]

_CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")


def _check_frame(name: str, frame: Any) -> np.ndarray:
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim != 3:
        raise ValueError(
            f"{name} must be a (H, W, 3) uint8 RGB array, got "
            f"{type(frame).__name__} {getattr(frame, 'dtype', '')} {getattr(frame, 'shape', '')}"
        )
    if frame.shape[2] != 3 or frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty (H, W, 3) uint8 RGB array, got {frame.shape}")
    return frame


def _check_color(name: str, color: Sequence[int]) -> np.ndarray:
    rgb = np.asarray(color, dtype=float)
    if rgb.shape != (3,) or not np.all((rgb >= 0) & (rgb <= 255)):
        raise ValueError(f"{name}={color!r} must be an (r, g, b) triple of 0..255")
    return rgb.astype(np.float32)


@functools.lru_cache(maxsize=8)
def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        # Pillow >= 10.1 with FreeType: the bundled Aileron font, scalable; no font file needed.
        return ImageFont.load_default(size=size)
    except (TypeError, AttributeError, OSError, ImportError):  # old Pillow or no FreeType
        return ImageFont.load_default()


@functools.lru_cache(maxsize=512)
def _glyph(char: str, size: int) -> tuple[np.ndarray, int, float]:
    """One character's coverage on a full line height: ``(mask, left offset px, advance px)``.

    The mask is ``ascent + descent`` rows high with the baseline at row ``ascent``, so glyphs
    placed side by side line up; the offset is where its column 0 sits from the pen position
    (negative for a glyph that reaches left of it).
    """
    from PIL import Image, ImageDraw

    font = _font(size)
    ascent, descent = font.getmetrics()
    left, _top, right, _bottom = font.getbbox(char)
    advance = float(font.getlength(char))
    shift = min(0, int(math.floor(left)))
    width = max(1, int(math.ceil(max(right, advance))) - shift)
    image = Image.new("L", (width, ascent + descent), 0)
    ImageDraw.Draw(image).text((-shift, 0), char, fill=255, font=font)
    return np.asarray(image, dtype=np.float32) / 255.0, shift, advance


def _line_mask(line: str, size: int) -> np.ndarray:
    """One line's coverage from cached glyphs (no kerning): ``(ascent + descent, w)``."""
    glyphs = [_glyph(c, size) for c in line]
    pen = 0.0
    places = []
    for _mask, shift, advance in glyphs:
        places.append(int(round(pen)) + shift)
        pen += advance
    lo = min([0, *places])
    ends = [p + g[0].shape[1] for p, g in zip(places, glyphs, strict=True)]
    width = max([int(math.ceil(pen)), *ends]) - lo
    height = glyphs[0][0].shape[0] if glyphs else 1
    out = np.zeros((height, max(1, width)), dtype=np.float32)
    for (mask, _shift, _advance), place in zip(glyphs, places, strict=True):
        view = out[:, place - lo : place - lo + mask.shape[1]]
        np.maximum(view, mask, out=view)
    return out


@functools.lru_cache(maxsize=512)
def _text_mask(text: str, size: int) -> np.ndarray:
    """Coverage of ``text`` in the default font: ``(h, w)`` float32 in [0, 1], tight box.

    Composed from per-character masks cached once (:func:`_glyph`): an overlay whose time
    changes every frame then costs array copies, not a FreeType layout per frame. Pillow's
    bitmap fallback font (no FreeType) is drawn whole.
    """
    from PIL import Image, ImageDraw

    font = _font(size)
    spacing = max(2, size // 4)
    if hasattr(font, "getmetrics"):
        lines = [_line_mask(line, size) for line in text.split("\n")]
        step = lines[0].shape[0] + spacing
        width = max(m.shape[1] for m in lines)
        full = np.zeros((step * (len(lines) - 1) + lines[-1].shape[0], width), dtype=np.float32)
        for i, m in enumerate(lines):
            full[i * step : i * step + m.shape[0], : m.shape[1]] = m
        rows = np.flatnonzero(full.any(axis=1))
        cols = np.flatnonzero(full.any(axis=0))
        if rows.size == 0:
            mask = np.zeros((1, 1), dtype=np.float32)
        else:
            mask = np.ascontiguousarray(full[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1])
    else:  # pragma: no cover - Pillow without FreeType
        probe = ImageDraw.Draw(Image.new("L", (1, 1)))
        left, top, right, bottom = probe.multiline_textbbox(
            (0, 0), text, font=font, spacing=spacing
        )
        image = Image.new("L", (max(1, right - left), max(1, bottom - top)), 0)
        ImageDraw.Draw(image).multiline_text(
            (-left, -top), text, fill=255, font=font, spacing=spacing
        )
        mask = np.asarray(image, dtype=np.float32) / 255.0
    mask.setflags(write=False)  # cached: shared between calls
    return mask


def draw_text(
    frame: np.ndarray,
    text: str,
    *,
    corner: str = "top-left",
    margin: int = 8,
    size: int = 16,
    color: Sequence[int] = (255, 255, 255),
    background: Sequence[int] | None = (0, 0, 0),
    background_alpha: float = 0.55,
    padding: int = 4,
) -> np.ndarray:
    """Draw ``text`` into ``frame`` in place, on a translucent box, and return ``frame``.

    Only the text's box is touched (a few hundred µs at most), so it is cheap per video frame.
    Text that does not fit is clipped at the frame's edges.

    Parameters
    ----------
    frame : np.ndarray
        ``(H, W, 3)`` uint8 RGB, written in place.
    text : str
        One or more lines (``"\\n"``).
    corner : {"top-left", "top-right", "bottom-left", "bottom-right"}
        Where the box sits, ``margin`` pixels from the frame's edges.
    margin, padding : int
        Pixels between the frame edge and the box, and between the box and the text.
    size : int
        Font size, pixels (Pillow's default font; its fixed bitmap font if FreeType is missing).
    color, background : (r, g, b) of 0..255
        Text colour and box colour; ``background=None`` draws no box.
    background_alpha : float
        Opacity of the box, 0..1.
    """
    frame = _check_frame("frame", frame)
    if corner not in _CORNERS:
        raise ValueError(f"corner={corner!r}; allowed: {', '.join(_CORNERS)}")
    margin = int(margin)
    padding = int(padding)
    if margin < 0 or padding < 0:
        raise ValueError(f"margin={margin} and padding={padding} must be >= 0 pixels")
    size = positive_int("size", size, "number of pixels")
    if not 0.0 <= background_alpha <= 1.0:
        raise ValueError(f"background_alpha={background_alpha!r} must be within 0..1")
    fg = _check_color("color", color)
    if not text:
        return frame
    mask = _text_mask(str(text), size)
    box_h, box_w = mask.shape[0] + 2 * padding, mask.shape[1] + 2 * padding
    height, width = frame.shape[:2]
    top = margin if corner.startswith("top") else height - margin - box_h
    left = margin if corner.endswith("left") else width - margin - box_w
    # Clip the box to the frame; the mask is cropped by the same amounts.
    y0, x0 = max(top, 0), max(left, 0)
    y1, x1 = min(top + box_h, height), min(left + box_w, width)
    if y1 <= y0 or x1 <= x0:
        return frame
    region = frame[y0:y1, x0:x1].astype(np.float32)
    if background is not None:
        bg = _check_color("background", background)
        region += (bg - region) * np.float32(background_alpha)
    coverage = np.zeros((box_h, box_w), dtype=np.float32)
    coverage[padding : padding + mask.shape[0], padding : padding + mask.shape[1]] = mask
    coverage = coverage[y0 - top : y1 - top, x0 - left : x1 - left, None]
    region += (fg - region) * coverage
    frame[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
    return frame


def format_overlay(
    t: float | None = None,
    controller: str | None = None,
    scenario: str | None = None,
    extra: Sequence[str] = (),
) -> str:
    """The overlay's text: ``"<controller> | <scenario>"`` then ``"t = 12.34 s"``, then ``extra``.

    Parameters
    ----------
    t : float, optional
        Simulated time, s (finite).
    controller, scenario : str, optional
        Names shown on the first line.
    extra : sequence of str
        Further lines, e.g. ``"x_ref = 150 mm"``.
    """
    lines = []
    names = [str(s) for s in (controller, scenario) if s]
    if names:
        lines.append(" | ".join(names))
    if t is not None:
        if not math.isfinite(float(t)):
            raise ValueError(f"t={t!r} must be a finite time in seconds")
        lines.append(f"t = {float(t):.2f} s")
    lines.extend(str(s) for s in extra)
    return "\n".join(lines)


def overlay_info(
    frame: np.ndarray,
    *,
    t: float | None = None,
    controller: str | None = None,
    scenario: str | None = None,
    extra: Sequence[str] = (),
    **text_kwargs: Any,
) -> np.ndarray:
    """Draw the time / controller / scenario overlay (:func:`format_overlay`) in place.

    ``text_kwargs`` go to :func:`draw_text` (``corner``, ``size``, colours...). Returns
    ``frame``.
    """
    return draw_text(frame, format_overlay(t, controller, scenario, extra), **text_kwargs)


def side_by_side(
    frames: Sequence[np.ndarray],
    labels: Sequence[str] | None = None,
    *,
    separator: int = 4,
    separator_color: Sequence[int] = (255, 255, 255),
    label_size: int = 18,
) -> np.ndarray:
    """Compose equal-height frames left to right, with a thin separator and optional labels.

    Parameters
    ----------
    frames : sequence of np.ndarray
        ``(H, W_i, 3)`` uint8 RGB, all of the same height H.
    labels : sequence of str, optional
        One per frame (e.g. ``["PD", "PPO"]``), drawn at each panel's top left.
    separator : int
        Width of the bar between panels, pixels (>= 0).
    separator_color : (r, g, b)
        Its colour.
    label_size : int
        Font size of the labels, pixels.

    Returns
    -------
    np.ndarray
        ``(H, sum(W_i) + separator * (n - 1), 3)`` uint8, a new array.
    """
    frames = list(frames)
    if not frames:
        raise ValueError("frames must hold at least one (H, W, 3) uint8 frame")
    for i, frame in enumerate(frames):
        _check_frame(f"frames[{i}]", frame)
    heights = {f.shape[0] for f in frames}
    if len(heights) != 1:
        raise ValueError(f"frames must have equal heights; got shapes {[f.shape for f in frames]}")
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(frames):
            raise ValueError(f"labels has {len(labels)} entries for {len(frames)} frames")
    separator = int(separator)
    if separator < 0:
        raise ValueError(f"separator={separator} must be >= 0 pixels")
    bar = _check_color("separator_color", separator_color).astype(np.uint8)
    height = frames[0].shape[0]
    width = sum(f.shape[1] for f in frames) + separator * (len(frames) - 1)
    out = np.empty((height, width, 3), dtype=np.uint8)
    left = 0
    for i, frame in enumerate(frames):
        if i:
            out[:, left : left + separator] = bar
            left += separator
        panel = out[:, left : left + frame.shape[1]]
        panel[:] = frame
        if labels is not None and labels[i]:
            draw_text(panel, str(labels[i]), corner="top-left", size=label_size)
        left += frame.shape[1]
    return out
