"""Offscreen rendering and video for the bench, headless (OSMesa) or with a display.

The layer the Gymnasium environment (``render_mode="rgb_array"``) and the benchmark's videos
are built on:

- :func:`configure_gl` (:mod:`~ballbeam_env.rendering.gl`) picks a GL backend before MuJoCo is
  imported: OSMesa (software GL) when nothing is set and there is no display.
- :class:`FrameRenderer` (:mod:`~ballbeam_env.rendering.frames`) owns one ``mujoco.Renderer``
  and renders ``(H, W, 3)`` uint8 frames from a named camera, with the bench's
  ``reference_marker`` site moved to the reference position along the beam (or hidden).
- :func:`draw_text`, :func:`overlay_info` and :func:`side_by_side`
  (:mod:`~ballbeam_env.rendering.overlays`) draw a time/label overlay and compose panels, with
  Pillow's default font and numpy only.
- :class:`StripChart` and :func:`stack_strip` (:mod:`~ballbeam_env.rendering.strip`) draw
  x(t) and x_ref(t) so far in a strip under a frame (on in the benchmark's videos).
- :class:`~ballbeam_env.rendering.viewer.HumanViewer` is ``render_mode="human"``: MuJoCo's
  interactive viewer in real time (it needs a display; imported by the environment only then).
- :class:`VideoWriter` and :func:`record_video` (:mod:`~ballbeam_env.rendering.video`) write
  H.264 mp4 through the ffmpeg binary that ships with ``imageio-ffmpeg``, atomically: an
  interrupted run leaves no half-written file.

MuJoCo binds its GL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``, so these
modules import ``mujoco`` lazily (inside functions): importing them, and calling
:func:`configure_gl`, before anything else imports ``mujoco`` is what makes the choice count.
See ``docs/rendering.md`` for the measured frame rates and the settings that matter.
"""

from __future__ import annotations

from ballbeam_env.rendering.frames import MARKER_SITE, FrameRenderer
from ballbeam_env.rendering.gl import RenderingUnavailableError, configure_gl, gl_problem
from ballbeam_env.rendering.overlays import draw_text, format_overlay, overlay_info, side_by_side
from ballbeam_env.rendering.strip import StripChart, stack_strip
from ballbeam_env.rendering.video import X264_PRESETS, VideoWriter, record_video

__all__ = [
    "configure_gl",
    "gl_problem",
    "RenderingUnavailableError",
    "FrameRenderer",
    "draw_text",
    "format_overlay",
    "overlay_info",
    "side_by_side",
    "StripChart",
    "stack_strip",
    "VideoWriter",
    "record_video",
    "MARKER_SITE",
    "X264_PRESETS",
]
