"""A pseudo-terminal that stands for the bench's Arduino serial port (raw, 115 200 baud).

The twin holds the pty's master side; a client (pyserial, a terminal program) opens the slave
path. The twin keeps its own handle on the slave open, so that a client may close and reopen
the port without the master seeing end-of-file. Output the client does not read is dropped
once the pty's buffer is full, as a USB-serial adapter drops it with no one listening.
"""

from __future__ import annotations

import errno
import os
import select
import termios
import tty

__all__ = ["PtyPort"]

_BAUD = {9600: termios.B9600, 57600: termios.B57600, 115200: termios.B115200}


class PtyPort:
    """The master side of a raw pty; :attr:`path` is the device a client opens.

    Parameters
    ----------
    baud
        The speed set on the line (a pty moves bytes as fast as they come; the speed is what
        a client reads back with ``tcgetattr``). One of 9600, 57600, 115200.
    """

    def __init__(self, baud: int = 115200) -> None:
        if baud not in _BAUD:
            raise ValueError(f"baud={baud!r}; allowed: {sorted(_BAUD)}")
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)
        tty.setraw(self._slave)  # no echo, no line editing, no CR/LF translation
        attrs = termios.tcgetattr(self._slave)
        attrs[4] = attrs[5] = _BAUD[baud]  # ispeed, ospeed
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)
        self.dropped = 0
        """Bytes of output dropped because no client read them."""

    def read(self, timeout: float = 0.0) -> bytes:
        """The bytes the client has sent, waiting up to ``timeout`` s for the first one."""
        chunks = []
        ready, _, _ = select.select([self.master], [], [], max(timeout, 0.0))
        while ready:
            try:
                chunk = os.read(self.master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:  # EIO: no slave open (cannot happen while we hold one)
                if exc.errno == errno.EIO:
                    break
                raise
            if not chunk:
                break
            chunks.append(chunk)
            ready, _, _ = select.select([self.master], [], [], 0.0)
        return b"".join(chunks)

    def write(self, data: bytes, wait: float = 0.0) -> int:
        """Write ``data``, waiting up to ``wait`` s for room; returns the bytes dropped."""
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.master, view) :]
                continue
            except BlockingIOError:
                pass
            _, ready, _ = select.select([], [self.master], [], max(wait, 0.0))
            if not ready:
                break
        self.dropped += len(view)
        return len(view)

    def close(self) -> None:
        """Close both sides (the client then reads end-of-file or an error)."""
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> PtyPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
