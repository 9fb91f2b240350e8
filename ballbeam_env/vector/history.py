"""A frame stack for a batch of benches: the layout of ``controllers.ppo.ObservationHistory``.

Each bench's input is its last ``n_stack`` frames, oldest first, flattened; a frame is the
observation (flattened), then the previous action when ``append_action``, then ``extra``
values (a residual policy's base action). At the first frame of an episode the whole stack is
filled with copies of that frame. One array operation per push for all benches.
"""

from __future__ import annotations

import numpy as np

from ballbeam_env.checks import positive_int

__all__ = ["BatchedHistory"]


class BatchedHistory:
    """The last ``n_stack`` frames of each of ``num_envs`` benches (float32)."""

    def __init__(
        self, num_envs: int, n_stack: int, obs_dim: int, append_action: bool, extra: int = 0
    ) -> None:
        self.num_envs = positive_int("num_envs", num_envs)
        self.n_stack = positive_int("n_stack", n_stack, "(frames)")
        self.obs_dim = positive_int("obs_dim", obs_dim)
        self.append_action = bool(append_action)
        self.extra = int(extra)
        self.frame_dim = self.obs_dim + int(self.append_action) + self.extra
        self.size = self.n_stack * self.frame_dim
        self._buffer = np.zeros((self.num_envs, self.n_stack, self.frame_dim), dtype=np.float32)
        self._empty = np.ones(self.num_envs, dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the past of the benches of ``mask`` (all if None): their next push starts an
        episode."""
        if mask is None:
            self._empty[:] = True
        else:
            self._empty[np.asarray(mask, dtype=bool)] = True

    def push(
        self,
        obs: np.ndarray,
        last_action: np.ndarray | None = None,
        extra: np.ndarray | None = None,
        mask: np.ndarray | None = None,
    ) -> np.ndarray:
        """Add the newest frame of every bench (of the benches of ``mask``: then ``obs`` etc.
        hold only theirs); return their stacked inputs, shape ``(benches, size)``."""
        if mask is None:
            return self._push(self._buffer, self._empty, obs, last_action, extra)
        mask = np.asarray(mask, dtype=bool)
        buffer, empty = self._buffer[mask], self._empty[mask]
        out = self._push(buffer, empty, obs, last_action, extra)
        self._buffer[mask] = buffer
        self._empty[mask] = False
        return out

    def _push(
        self,
        buffer: np.ndarray,
        empty: np.ndarray,
        obs: np.ndarray,
        last_action: np.ndarray | None,
        extra: np.ndarray | None,
    ) -> np.ndarray:
        n, d = buffer.shape[0], self.obs_dim
        flat = np.asarray(obs, dtype=np.float32).reshape(n, -1)
        if flat.shape[1] != d:
            raise ValueError(f"observations have {flat.shape[1]} values each; expected {d}")
        buffer[:, :-1] = buffer[:, 1:]  # NumPy buffers the overlapping copy
        buffer[:, -1, :d] = flat
        if self.append_action:
            if last_action is None:
                raise ValueError("this history appends the previous action: pass last_action")
            buffer[:, -1, d] = np.asarray(last_action, dtype=np.float64).reshape(n)
        if self.extra:
            if extra is None:
                raise ValueError(f"this history holds {self.extra} extra value(s): pass extra")
            buffer[:, -1, self.frame_dim - self.extra :] = np.asarray(extra).reshape(n, -1)
        if empty.any():
            buffer[empty] = buffer[empty][:, -1:, :]
            empty[:] = False
        return buffer.reshape(n, -1).copy()
