"""The GL backend: choose OSMesa before MuJoCo is imported, and explain a missing context.

MuJoCo binds its GL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``: calling
:func:`configure_gl` before anything else imports ``mujoco`` is what makes the choice count.
"""

from __future__ import annotations

import functools
import os
import sys
import warnings

__all__ = [
    "RenderingUnavailableError",
    "check_frame_size",
    "configure_gl",
    "gl_problem",
    "max_frame_size",
]

_INSTALL_HINT = (
    "Headless rendering needs OSMesa (software OpenGL): `apt-get install -y libosmesa6` and "
    "`pip install PyOpenGL`, with MUJOCO_GL=osmesa set before mujoco is first imported "
    "(ballbeam_env.rendering.configure_gl() sets it when nothing is set and there is no "
    "display; importing ballbeam_env before mujoco calls it). With a GPU and EGL, "
    "MUJOCO_GL=egl is faster; with a display, leave MUJOCO_GL unset (GLFW)."
)


# --- GL backend ----------------------------------------------------------------------------


class RenderingUnavailableError(RuntimeError):
    """No OpenGL context could be created for offscreen rendering (see the message's hint)."""


def _env_set(name: str) -> bool:
    # An empty variable counts as unset: that is how MuJoCo reads MUJOCO_GL too (its default).
    return bool(os.environ.get(name, "").strip())


def _bound_backend() -> str | None:
    """The GL backend MuJoCo bound at import (``"osmesa"``, ``"egl"``, ``"glfw"``...), or None.

    None when MuJoCo's rendering module has not been imported yet, so the environment
    variables still decide.
    """
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is None:
        module = sys.modules.get("mujoco.gl_context")  # older MuJoCo releases
    if module is None:
        return None
    cls = getattr(module, "GLContext", None)
    if cls is None:
        return "disabled"
    # e.g. "mujoco.osmesa" -> "osmesa"; MuJoCo's placeholder for a failed import lives in the
    # gl_context module itself.
    name = getattr(cls, "__module__", "") or ""
    if not name.startswith("mujoco.") or name.endswith("gl_context"):
        return "unavailable"
    return name.rsplit(".", 1)[-1]


def configure_gl() -> str | None:
    """Choose OSMesa for MuJoCo when nothing is chosen and there is no display.

    Sets ``MUJOCO_GL=osmesa`` and ``PYOPENGL_PLATFORM=osmesa`` only when neither variable is set
    (empty counts as unset) and neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is; otherwise the
    user's or the desktop's choice stands. Idempotent: later calls see the variables set and do
    nothing.

    It must run **before ``mujoco`` is first imported** to have any effect, because MuJoCo
    binds its GL backend at import time (``ballbeam_env/__init__.py`` calls it first thing).
    If it sets the variables after MuJoCo has already bound another backend, it warns.

    Returns
    -------
    str or None
        The value of ``MUJOCO_GL`` after the call (None: unset, MuJoCo's default GLFW).

    Warns
    -----
    RuntimeWarning
        When it set ``MUJOCO_GL`` but ``mujoco`` had already been imported with another backend.
    """
    nothing_chosen = not (_env_set("MUJOCO_GL") or _env_set("PYOPENGL_PLATFORM"))
    has_display = _env_set("DISPLAY") or _env_set("WAYLAND_DISPLAY")
    if nothing_chosen and not has_display:
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ["PYOPENGL_PLATFORM"] = "osmesa"
        bound = _bound_backend()
        if bound is not None and bound != "osmesa":
            warnings.warn(
                f"configure_gl() set MUJOCO_GL=osmesa after mujoco was imported with the "
                f"{bound!r} GL backend, so it has no effect in this process. Import ballbeam_env "
                "(or call configure_gl(), or export MUJOCO_GL=osmesa) before importing mujoco.",
                RuntimeWarning,
                stacklevel=2,
            )
    return os.environ.get("MUJOCO_GL") or None


def _gl_diagnosis(exc: BaseException) -> str:
    env = ", ".join(
        f"{name}={os.environ.get(name)!r}"
        for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")
    )
    bound = _bound_backend()
    mismatch = ""
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    if bound is not None and wanted and bound != wanted:
        mismatch = (
            f" MuJoCo bound the {bound!r} backend when it was imported, before MUJOCO_GL was "
            f"set to {wanted!r}: set it before the first `import mujoco`."
        )
    return (
        f"cannot create an OpenGL context for offscreen rendering ({type(exc).__name__}: "
        f"{exc}). Environment: {env}; MuJoCo's bound backend: {bound!r}.{mismatch} "
        f"{_INSTALL_HINT}"
    )


def gl_problem() -> str | None:
    """None if an offscreen OpenGL context can be made here, else one line saying how to fix it.

    For a check before any work (``ballbeam bench`` makes it before simulating): a 1 × 1
    renderer of MuJoCo's bound backend is made and closed (tens of ms).
    """
    try:
        import mujoco

        from ballbeam_env.callbacks import callbacks_suspended

        with callbacks_suspended():
            model = mujoco.MjModel.from_xml_string("<mujoco/>")
        # A whole renderer: a context alone can be made without a working GL (GLFW without a
        # display makes one; loading GL into it is what fails). GLFW's own warnings are the
        # failure's, said once below.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mujoco.Renderer(model, 1, 1).close()
    except Exception as exc:  # noqa: BLE001 - any failure means no rendering here
        backend = os.environ.get("MUJOCO_GL", "").strip().lower() or "glfw"
        cause = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        if backend == "osmesa":
            fix = "install OSMesa (`apt-get install -y libosmesa6`)"
        elif backend == "glfw":
            fix = "set MUJOCO_GL=osmesa (headless) or run under a display"
        else:
            fix = f"make MUJOCO_GL={backend} work, or set MUJOCO_GL=osmesa with OSMesa installed"
        return (
            f"no OpenGL context for offscreen rendering with MUJOCO_GL={backend} ({cause}); {fix}"
        )
    return None


# --- the largest frame -------------------------------------------------------------------


@functools.cache
def max_frame_size() -> int | None:
    """The largest offscreen buffer side, px, this process's GL backend can allocate.

    ``GL_MAX_RENDERBUFFER_SIZE`` (bounded by ``GL_MAX_VIEWPORT_DIMS``) of a 1 × 1 context of
    MuJoCo's bound backend, queried once (about 15 ms with OSMesa, which allows 16384). None
    when no context can be made: rendering then explains why, when it is first tried.
    """
    try:
        import mujoco
        from OpenGL import GL

        context = mujoco.GLContext(1, 1)
        try:
            context.make_current()
            buffer = int(GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE))
            viewport = min(int(v) for v in GL.glGetIntegerv(GL.GL_MAX_VIEWPORT_DIMS))
        finally:
            context.free()
    except Exception:  # no GL here: the first render explains it (_gl_diagnosis)
        return None
    return min(buffer, viewport) if buffer > 0 and viewport > 0 else None


def check_frame_size(width: int, height: int) -> None:
    """Refuse a frame larger than the GL's largest offscreen buffer (:func:`max_frame_size`).

    MuJoCo allocates the model's offscreen buffer, ``<visual><global offwidth offheight>``, at
    the first render; past the GL's limit it fails there ("Offscreen framebuffer is not
    complete"). This check moves that failure to where the size is given.

    Raises
    ------
    ValueError
        Naming ``width`` or ``height``, the allowed range and the backend.
    """
    limit = max_frame_size()
    if limit is None:
        return
    for name, value, attr in (("width", width, "offwidth"), ("height", height, "offheight")):
        if value > limit:
            backend = _bound_backend() or os.environ.get("MUJOCO_GL") or "default"
            raise ValueError(
                f"{name}={value} exceeds the offscreen buffer MuJoCo can allocate: the model's "
                f"<visual><global {attr}> is grown to the frame size, and the {backend} GL "
                f"backend allows at most {limit} px (GL_MAX_RENDERBUFFER_SIZE); allowed "
                f"{name}: 1..{limit} (a larger frame needs another backend, e.g. MUJOCO_GL=egl)"
            )
