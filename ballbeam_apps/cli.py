"""The ``ballbeam`` command: ``bench``, ``train``, ``perf``, ``export-c``, ``serial``, ``fit``.

``ballbeam bench ...`` runs the benchmark (:mod:`ballbeam_apps.benchmark`); ``ballbeam train
...`` and ``ballbeam perf ...`` hand every remaining argument to ``ballbeam_apps.training.main``
and ``ballbeam_apps.perf.main``. Those are imported only when asked for, so that the benchmark does
not pay for (or depend on) the training stack, and a missing one gives a clear message.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

__all__ = ["main", "SUBCOMMANDS"]

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("ballbeam_apps.benchmark", "compare controllers headless: tables, plots, videos"),
    "train": ("ballbeam_apps.training", "train a policy (PPO; options: `ballbeam train --help`)"),
    "perf": ("ballbeam_apps.perf", "measure the simulator's speed (`ballbeam perf --help`)"),
    "export-c": ("ballbeam_apps.export_c", "a controller as C for the bench's Arduino Uno"),
    "serial": ("ballbeam_apps.serial_twin", "the bench's Arduino on a pty (`ballbeam serial -h`)"),
    "fit": ("ballbeam_apps.fitting", "fit a bench file to a firmware log (`ballbeam fit -h`)"),
    "sweep": ("ballbeam_apps.cluster", "sweep `ballbeam train` configurations on Ray Tune"),
}
"""Subcommand -> (module whose ``main(argv)`` runs it, one-line description)."""


def _usage() -> str:
    lines = ["usage: ballbeam {" + ",".join(SUBCOMMANDS) + "} [options]", "", "subcommands:"]
    lines += [f"  {name:<8} {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
    lines += ["", "`ballbeam <subcommand> --help` shows a subcommand's options."]
    return "\n".join(lines)


def _load(name: str) -> Callable[[Sequence[str]], int | None]:
    module_name = SUBCOMMANDS[name][0]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:  # the module exists; something it imports does not
            raise SystemExit(
                f"ballbeam {name}: {module_name} needs {exc.name!r}, which is not installed "
                f'({exc}); `pip install "ballbeam[all]"` installs the optional dependencies'
            ) from exc
        raise SystemExit(
            f"ballbeam {name}: not available in this installation ({module_name} is missing)"
        ) from exc
    entry = getattr(module, "main", None)
    if not callable(entry):
        raise SystemExit(f"ballbeam {name}: {module_name} has no main(argv) function")
    return entry


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ballbeam <subcommand> [args...]``; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``ballbeam`` (default: ``sys.argv[1:]``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(
            f"ballbeam: unknown subcommand {name!r}; valid subcommands: {', '.join(SUBCOMMANDS)}",
            file=sys.stderr,
        )
        print(_usage(), file=sys.stderr)
        return 2
    status = _load(name)(rest)
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
