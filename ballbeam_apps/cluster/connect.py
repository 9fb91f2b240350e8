"""Connecting to Ray: a cluster's address, ``auto``, or a local instance on the loopback.

Ray turns a loopback address (``127.0.0.1``) into the machine's outward address before it
connects, and a cluster whose nodes listen on the loopback only is then unreachable; with
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` set before Ray is imported it keeps the loopback. This
module sets it for a loopback address or a local instance, and says how to install Ray when it
is missing.

Ray's workers start in the driver's working directory, with it first on ``sys.path``: a driver
started inside a source checkout would make them import the checkout (which is not an
installed package: no ``ballbeam_env.assets``) instead of the installed ballbeam.
:func:`neutral_cwd` connects from the temporary directory instead.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from typing import Any

__all__ = [
    "INSTALL_HINT",
    "LOOPBACK_ENV",
    "RayMissing",
    "connect",
    "import_ray",
    "is_loopback",
    "neutral_cwd",
]

INSTALL_HINT = 'pip install "ballbeam[cluster]"'
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray's switch that makes it resolve its node address to the loopback (read at import)."""


class RayMissing(RuntimeError):
    """Ray (or Ray Tune) is not installed."""


def is_loopback(address: str | None) -> bool:
    """Whether ``address`` (``host:port``) names this machine's loopback (None: local Ray)."""
    if address is None:
        return True
    host = address.rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1")


def import_ray(address: str | None = None) -> Any:
    """The ``ray`` module, imported loopback-safe for ``address``; :class:`RayMissing` if absent."""
    if is_loopback(address):
        os.environ.setdefault(LOOPBACK_ENV, "0")
    try:
        import ray
    except ModuleNotFoundError as exc:
        raise RayMissing(f"Ray is not installed ({exc}); {INSTALL_HINT}") from exc
    return ray


@contextlib.contextmanager
def neutral_cwd() -> Iterator[None]:
    """Run the block in the temporary directory (Ray's workers take the driver's working
    directory as theirs when it connects), then return to the caller's."""
    here = os.getcwd()
    os.chdir(tempfile.gettempdir())
    try:
        yield
    finally:
        os.chdir(here)


def connect(address: str | None, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray at ``address`` (``auto``, ``host:port``; None: start a
    local instance with ``num_cpus`` CPUs on the loopback). Returns whether this call
    connected, i.e. whether the caller should ``ray.shutdown()``: an already connected process
    (a test's cluster) is left as it is."""
    ray = import_ray(address)
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
    if is_loopback(address):
        kwargs["_node_ip_address"] = "127.0.0.1"
    with neutral_cwd():
        if address is None:
            ray.init(num_cpus=num_cpus, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    return True
