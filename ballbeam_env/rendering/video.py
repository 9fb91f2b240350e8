"""H.264 mp4 files through the ffmpeg binary of ``imageio-ffmpeg``, written atomically.

An interrupted run leaves no half-written file: frames go to a hidden temporary file that is
renamed onto the target only when the writer closes cleanly.
"""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import tempfile
import weakref
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ballbeam_env.rendering.overlays import _check_frame
from ballbeam_env.tempfiles import temp_name

__all__ = ["X264_PRESETS", "VideoWriter", "record_video"]

#: The x264 speed presets VideoWriter accepts, fastest first.
X264_PRESETS = (
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
)


class _Encoding:
    """The ffmpeg process and temporary file of one video; :meth:`abort` is idempotent."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.proc: subprocess.Popen[bytes] | None = None
        self.log: Any = None  # ffmpeg's stderr, a temporary file (a pipe could fill and block)

    def abort(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            with contextlib.suppress(Exception):
                self.proc.stdin.close()  # type: ignore[union-attr]
            self.proc.wait()
            self.proc = None
        if self.log is not None:
            self.log.close()
            self.log = None
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()

    def ffmpeg_log(self) -> str:
        if self.log is None:
            return ""
        self.log.seek(0)
        return self.log.read().decode(errors="replace").strip()


class VideoWriter:
    """Write RGB frames to an H.264 mp4, atomically.

    Frames go to a hidden temporary file in the target's directory (``.<name>.<random>.tmp``),
    which is renamed onto ``path`` only when :meth:`close` succeeds; on an exception inside a
    ``with`` block, on :meth:`abort`, or if the writer is garbage-collected unclosed, ffmpeg is
    killed and the temporary file deleted. An interrupted run therefore never leaves a
    half-written mp4 (an existing file at ``path`` is replaced only by a complete one).

    Encoding: the ffmpeg binary of ``imageio-ffmpeg``, libx264, ``yuv420p`` (plays everywhere),
    ``+faststart``. ``yuv420p`` needs even dimensions, so a frame of odd width or height is
    padded by one pixel (its last column/row repeated).

    Parameters
    ----------
    path : str or os.PathLike
        Target file, ending in ``.mp4``; its directory must exist and be writable.
    fps : float
        Frame rate, frames/s, > 0 (the environment's: 1 / 0.02 s = 50).
    crf : int, default 23
        x264 constant rate factor, 0 (lossless) .. 51 (worst); 23 is x264's default.
    preset : str, default "veryfast"
        x264 speed preset: about 3 ms per 640 × 480 frame on the project machine, a third
        less than "medium", for files of the same size (docs/rendering.md).

    Raises
    ------
    ValueError
        ``fps`` not finite and positive, ``crf`` or ``preset`` out of range, ``path`` not an mp4.
    OSError
        The directory does not exist or is not writable (the message names it).

    Examples
    --------
    >>> with VideoWriter("results/pd_square.mp4", fps=50) as video:  # doctest: +SKIP
    ...     for frame in frames:
    ...         video.append(frame)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        fps: float,
        *,
        crf: int = 23,
        preset: str = "veryfast",
    ) -> None:
        try:
            fps_value = float(fps)
        except (TypeError, ValueError):
            fps_value = math.nan
        if not (math.isfinite(fps_value) and fps_value > 0):
            raise ValueError(f"fps={fps!r} must be a finite number of frames per second > 0")
        if isinstance(crf, bool) or not isinstance(crf, (int, np.integer)) or not 0 <= crf <= 51:
            raise ValueError(f"crf={crf!r} must be an integer within 0..51 (x264 quality)")
        if preset not in X264_PRESETS:
            raise ValueError(f"preset={preset!r}; allowed x264 presets: {', '.join(X264_PRESETS)}")
        target = Path(os.fspath(path))
        if target.suffix.lower() != ".mp4":
            raise ValueError(f"path={str(target)!r} must name an .mp4 file")
        target = target.absolute()
        directory = target.parent
        if not directory.is_dir():
            raise FileNotFoundError(
                f"cannot write video {str(target)!r}: directory {str(directory)!r} does not exist"
            )
        if target.is_dir():
            raise IsADirectoryError(f"cannot write video {str(target)!r}: it is a directory")
        # Probe writability with a real file (os.access is meaningless for root and on some
        # network file systems).
        try:
            fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=directory)
        except OSError as exc:
            raise PermissionError(
                f"cannot write video {str(target)!r}: directory {str(directory)!r} is not "
                f"writable ({exc.strerror or exc})"
            ) from exc
        os.close(fd)
        os.unlink(probe)

        self._path = target
        self._fps = Fraction(fps_value).limit_denominator(1001)
        self._crf = int(crf)
        self._preset = preset
        self._shape: tuple[int, int] | None = None  # (H, W) of the incoming frames
        self._frames = 0
        self._closed = False
        self._finished = False  # closed successfully: the video is at self._path
        tmp = temp_name(directory / target.name)
        self._enc = _Encoding(tmp)
        self._finalizer = weakref.finalize(self, self._enc.abort)

    @property
    def path(self) -> Path:
        """The final video file (it exists only after a successful :meth:`close`)."""
        return self._path

    @property
    def fps(self) -> float:
        """Frame rate, frames/s."""
        return float(self._fps)

    @property
    def frames_written(self) -> int:
        """Number of frames appended so far."""
        return self._frames

    @property
    def closed(self) -> bool:
        """Whether the writer was closed or aborted."""
        return self._closed

    def _start(self, height: int, width: int) -> None:
        import imageio_ffmpeg

        out_w, out_h = width + width % 2, height + height % 2
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{out_w}x{out_h}",
            "-r",
            str(self._fps),
            "-i",
            "-",
            "-an",
            "-c:v",
            "libx264",
            "-preset",
            self._preset,
            "-crf",
            str(self._crf),
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-f",
            "mp4",  # the temporary name does not end in .mp4
            str(self._enc.tmp),
        ]
        self._enc.log = tempfile.TemporaryFile()
        # A new session: a Ctrl-C in the terminal reaches Python, which aborts (kills ffmpeg and
        # deletes the temporary file), instead of ffmpeg finalising a truncated video.
        self._enc.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=self._enc.log,
            start_new_session=True,
        )
        self._shape = (height, width)

    def append(self, frame: np.ndarray) -> None:
        """Append one ``(H, W, 3)`` uint8 RGB frame; every frame must have the first's shape.

        Raises
        ------
        ValueError
            Not a ``(H, W, 3)`` uint8 array, or a shape different from the first frame's.
        OSError
            ffmpeg stopped (its error output is in the message); the video is aborted.
        RuntimeError
            After :meth:`close` or :meth:`abort`.
        """
        if self._closed:
            raise RuntimeError(f"VideoWriter for {str(self._path)!r} is closed")
        frame = _check_frame("frame", frame)
        height, width = frame.shape[:2]
        if self._shape is None:
            self._start(height, width)
        elif (height, width) != self._shape:
            raise ValueError(
                f"frame shape {frame.shape} differs from the video's first frame "
                f"{self._shape + (3,)}; all frames of a video must have one size"
            )
        if height % 2 or width % 2:
            frame = np.pad(frame, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")
        try:
            self._enc.proc.stdin.write(np.ascontiguousarray(frame).data)  # type: ignore[union-attr]
        except (BrokenPipeError, OSError) as exc:
            log = self._enc.ffmpeg_log()
            self.abort()
            raise OSError(
                f"ffmpeg stopped while writing {str(self._path)!r}: {exc}; ffmpeg said: "
                f"{log or '(nothing)'}"
            ) from exc
        self._frames += 1

    def close(self) -> Path:
        """Finish the video and move it onto :attr:`path` (atomic rename); returns the path.

        Idempotent once it succeeded. Raises ``RuntimeError`` if no frame was written (an mp4
        without frames is not a video: nothing is saved) or after :meth:`abort`, and
        ``OSError`` if ffmpeg failed (its error output in the message); in every failure the
        temporary file is removed and ``path`` left as it was.
        """
        if self._finished:
            return self._path
        if self._closed:
            raise RuntimeError(f"VideoWriter for {str(self._path)!r} was aborted")
        if self._frames == 0:
            self.abort()
            raise RuntimeError(f"no frames were written; nothing saved to {str(self._path)!r}")
        enc = self._enc
        try:
            enc.proc.stdin.close()  # type: ignore[union-attr]
            code = enc.proc.wait()  # type: ignore[union-attr]
            if code != 0 or not enc.tmp.is_file() or enc.tmp.stat().st_size == 0:
                raise OSError(
                    f"ffmpeg failed (exit code {code}) writing {str(self._path)!r}: "
                    f"{enc.ffmpeg_log() or '(no output)'}"
                )
            with open(enc.tmp, "rb") as handle:
                os.fsync(handle.fileno())  # the data is on disk before the name is
            os.replace(enc.tmp, self._path)
        except BaseException:
            self.abort()
            raise
        enc.proc = None
        enc.log.close()
        enc.log = None
        self._closed = self._finished = True
        self._finalizer.detach()
        return self._path

    def abort(self) -> None:
        """Discard the video: kill ffmpeg, delete the temporary file (idempotent)."""
        self._closed = True
        self._finalizer()  # runs _Encoding.abort once

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        if exc_type is not None:
            self.abort()
        elif not self._closed:
            self.close()

    def __repr__(self) -> str:
        return f"VideoWriter({str(self._path)!r}, fps={float(self._fps):g}, frames={self._frames})"


def record_video(
    path: str | os.PathLike[str], frames: Iterable[np.ndarray], fps: float, **kwargs: Any
) -> Path:
    """Write every frame of ``frames`` into an mp4 at ``path``, atomically.

    ``frames`` may be a generator that renders as it goes (the video is written while it
    runs, never held in memory). ``kwargs`` go to :class:`VideoWriter` (``crf``, ``preset``).
    Returns the path of the finished video; on any exception nothing is left behind.
    """
    with VideoWriter(path, fps, **kwargs) as video:
        for frame in frames:
            video.append(frame)
    return video.path
