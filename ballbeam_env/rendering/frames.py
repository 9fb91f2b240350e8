"""Offscreen frames: :class:`FrameRenderer`, one ``mujoco.Renderer`` from a named camera.

The renderer moves the bench's ``reference_marker`` site to the reference position along the
beam (or hides it) and explains a missing GL backend (:mod:`ballbeam_env.rendering.gl`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ballbeam_env.checks import positive_int
from ballbeam_env.rendering.gl import RenderingUnavailableError, _gl_diagnosis, check_frame_size

if TYPE_CHECKING:  # pragma: no cover - typing only; mujoco is imported lazily (see the package)
    import mujoco

__all__ = ["MARKER_SITE", "FrameRenderer"]

#: Name of the site the renderer moves along the beam to show the reference (ballbeam.xml).
MARKER_SITE = "reference_marker"


class FrameRenderer:
    """Offscreen RGB frames of a MuJoCo model from one named camera.

    A thin owner of ``mujoco.Renderer``: validates its arguments, explains a missing GL backend,
    moves the bench's reference marker, and closes the GL context deterministically (``close()``,
    a ``with`` block, or at interpreter exit at the latest).

    Parameters
    ----------
    model : mujoco.MjModel
        The model to draw (e.g. ``BallBeamPhysics().model``). The renderer writes
        ``model.site_pos`` of the marker site and nothing else.
    width, height : int, default 640, 480
        Frame size in pixels; at most the model's offscreen buffer, ``<visual><global
        offwidth=... offheight=...>`` (640 × 480 in ``assets/scene.xml``).
    camera : str, default "front"
        Name of a camera of the model (the environment's ``camera_name``); the bench's scene has
        ``"front"`` and ``"perspective"``.
    marker_site : str, default "reference_marker"
        The site that shows the reference; it must ride on the beam body, its local x being the
        position along the beam. A model without it can still be rendered with
        ``reference_x=None``.

    Raises
    ------
    ValueError
        Unknown camera (the message lists the model's cameras), or a size that is not a positive
        integer within ``offwidth`` × ``offheight`` and the GL's largest buffer.
    RenderingUnavailableError
        No OpenGL context could be created (no OSMesa, or MuJoCo bound another backend); the
        message says what to set and install.

    Examples
    --------
    >>> with FrameRenderer(physics.model) as renderer:  # doctest: +SKIP
    ...     frame = renderer.render(physics.data, reference_x=0.1)  # (480, 640, 3) uint8
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        camera: str = "front",
        *,
        marker_site: str = MARKER_SITE,
    ) -> None:
        import mujoco

        self._width = positive_int("width", width, "number of pixels")
        self._height = positive_int("height", height, "number of pixels")
        off_w, off_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        for name, value, limit, attr in (
            ("width", self._width, off_w, "offwidth"),
            ("height", self._height, off_h, "offheight"),
        ):
            if value > limit:
                raise ValueError(
                    f"{name}={value} exceeds the model's offscreen buffer {attr}={limit} "
                    f"(allowed 1..{limit}). Raise it in the scene XML, "
                    f'<visual><global {attr}="{value}"/></visual>, or on the compiled model '
                    f"before creating the renderer: model.vis.global_.{attr} = {value}"
                )
        check_frame_size(self._width, self._height)  # the GL's own limit
        cameras = [model.camera(i).name for i in range(model.ncam)]
        if not isinstance(camera, str) or camera not in cameras:
            raise ValueError(
                f"camera={camera!r} (camera_name) is not a camera of this model; "
                f"valid camera names: {', '.join(repr(c) for c in cameras) or 'none'}"
            )
        self._model = model
        self._camera = camera
        self._camera_id = int(model.camera(camera).id)

        self._marker_id = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, marker_site))
        self._marker_site = marker_site
        self._marker_body = -1
        self._marker_limit = math.inf
        if self._marker_id >= 0:
            self._marker_body = int(model.site_bodyid[self._marker_id])
            # The marker must stay on its body's geometry (the beam): |x| up to the farthest
            # geom's reach. Loose, but it catches a reference in mm passed as metres.
            geoms = np.flatnonzero(model.geom_bodyid == self._marker_body)
            if geoms.size:
                reach = np.abs(model.geom_pos[geoms, 0]) + model.geom_rbound[geoms]
                self._marker_limit = float(reach.max())

        try:
            self._renderer: mujoco.Renderer | None = mujoco.Renderer(
                model, height=self._height, width=self._width
            )
        except ValueError:
            raise
        except Exception as exc:  # any failure to make a GL context: explain it
            raise RenderingUnavailableError(_gl_diagnosis(exc)) from exc
        # Close the GL context at exit at the latest, while the modules it needs still exist
        # (MuJoCo's own __del__ at interpreter teardown prints tracebacks).
        self._finalizer = weakref.finalize(self, self._renderer.close)

    # -- properties --
    @property
    def model(self) -> mujoco.MjModel:
        """The rendered model."""
        return self._model

    @property
    def width(self) -> int:
        """Frame width, pixels."""
        return self._width

    @property
    def height(self) -> int:
        """Frame height, pixels."""
        return self._height

    @property
    def camera(self) -> str:
        """Name of the camera the frames are taken from."""
        return self._camera

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._renderer is None

    @property
    def marker_limit(self) -> float:
        """Largest ``|reference_x|`` accepted, m (the reach of the marker's body's geoms)."""
        return self._marker_limit

    # -- rendering --
    def _check_reference(self, reference_x: float | None) -> float | None:
        if reference_x is None:
            return None
        if self._marker_id < 0:
            raise ValueError(
                f"reference_x={reference_x!r} given but the model has no site "
                f"{self._marker_site!r} to show it; pass reference_x=None"
            )
        try:
            value = float(reference_x)
        except (TypeError, ValueError):
            value = math.nan
        if not math.isfinite(value) or abs(value) > self._marker_limit:
            raise ValueError(
                f"reference_x={reference_x!r} must be a finite position along the beam in metres, "
                f"|reference_x| <= {self._marker_limit:.3f} m, or None to hide the marker"
            )
        return value

    def _place_marker(self, data: mujoco.MjData, reference_x: float | None) -> None:
        """Move (or hide) the marker in the scene just built from ``data``.

        ``data.site_xpos`` is only refreshed by ``mj_forward``, which the renderer must not call
        (it would run the servo's control callback). So the marker's scene geom is placed from
        the beam body's pose in ``data`` and the site's new local position.
        """
        import mujoco

        if self._marker_id < 0:
            return
        scene = self._renderer.scene  # type: ignore[union-attr]
        site_type = int(mujoco.mjtObj.mjOBJ_SITE)
        for i in range(scene.ngeom):
            geom = scene.geoms[i]
            if geom.objtype != site_type or geom.objid != self._marker_id:
                continue
            if reference_x is None:
                geom.rgba[3] = 0.0  # alpha 0: drawn as if absent (checked in the tests)
            else:
                self._model.site_pos[self._marker_id, 0] = reference_x
                body = self._marker_body
                rot = data.xmat[body].reshape(3, 3)
                geom.pos[:] = data.xpos[body] + rot @ self._model.site_pos[self._marker_id]
            return

    def render(self, data: mujoco.MjData, *, reference_x: float | None = None) -> np.ndarray:
        """One RGB frame of ``data`` from the camera.

        Parameters
        ----------
        data : mujoco.MjData
            State to draw, as of its last ``mj_forward``/``mj_step`` (which compute the poses
            drawn, the camera's included). Not modified.
        reference_x : float or None, optional
            Reference position along the beam, m: the marker site is moved there
            (``model.site_pos[site, 0]``); None hides the marker.

        Returns
        -------
        np.ndarray
            ``(height, width, 3)`` uint8 RGB, row 0 at the top; a new array each call.

        Raises
        ------
        ValueError
            ``reference_x`` not finite, off the beam, or given for a model without the marker.
            Also ``data`` of another model, or never forwarded.
        RuntimeError
            After :meth:`close`.
        """
        if self._renderer is None:
            raise RuntimeError("FrameRenderer.render() called after close()")
        if data.qpos.shape[0] != self._model.nq:
            raise ValueError(
                f"data has nq={data.qpos.shape[0]} but the renderer's model has "
                f"nq={self._model.nq}: pass the MjData of the model given to FrameRenderer"
            )
        if not data.cam_xmat[self._camera_id].any():
            # A fresh MjData: positions never computed, the camera would look from the origin.
            raise ValueError(
                "data has no camera pose yet (never forwarded): call mujoco.mj_forward(model, "
                "data), or mj_kinematics and mj_camlight, before rendering"
            )
        reference = self._check_reference(reference_x)
        self._renderer.update_scene(data, camera=self._camera_id)
        self._place_marker(data, reference)
        return self._renderer.render()

    def project(self, data: mujoco.MjData, point: Sequence[float]) -> tuple[float, float]:
        """Pixel coordinates of a world point in this renderer's frames.

        Parameters
        ----------
        data : mujoco.MjData
            Gives the camera's pose (``cam_xpos``, ``cam_xmat``).
        point : sequence of 3 floats
            World position, m.

        Returns
        -------
        (col, row) : tuple of float
            Column from the left and row from the top, pixels (pixel centres at integer + 0.5);
            may lie outside the frame. Raises ``ValueError`` for a point behind the camera.
        """
        cam = self._camera_id
        pos = np.asarray(data.cam_xpos[cam], dtype=float)
        rot = np.asarray(data.cam_xmat[cam], dtype=float).reshape(3, 3)
        local = rot.T @ (np.asarray(point, dtype=float).reshape(3) - pos)
        if local[2] >= 0.0:  # MuJoCo cameras look along their -z axis
            raise ValueError(f"point={tuple(point)} is behind camera {self._camera!r}")
        focal = 0.5 * self._height / math.tan(math.radians(float(self._model.cam_fovy[cam])) / 2)
        col = 0.5 * self._width + focal * local[0] / -local[2]
        row = 0.5 * self._height - focal * local[1] / -local[2]
        return float(col), float(row)

    def close(self) -> None:
        """Free the GL context (idempotent). Rendering afterwards raises ``RuntimeError``."""
        if self._renderer is not None:
            self._finalizer()  # runs self._renderer.close() once
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        # A GL context cannot cross processes; without this, pickle fails deep in the bindings.
        raise TypeError(
            "FrameRenderer holds an OpenGL context and cannot be pickled: create it lazily in "
            "the process that renders (e.g. on the first env.render()) and drop it from "
            "__getstate__"
        )

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"FrameRenderer({self._width}x{self._height}, camera={self._camera!r}, {state})"
