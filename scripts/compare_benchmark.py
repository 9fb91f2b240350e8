"""Compare two ``benchmark.json`` files: every metric must be identical.

    python scripts/compare_benchmark.py BEFORE.json AFTER.json

Exits 0 when the two runs scored the same numbers, 1 (printing each difference) otherwise.
Fields that differ between two runs of the same code are ignored: timings (``wall_s``, the
controllers' ``act_time_*`` and their spreads), package versions, the finishing time and the
cache keys (they hash the source code). Paths inside the output directory are compared relative
to it, so two runs into different ``--out`` folders compare equal.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

IGNORED_KEYS = frozenset({"wall_s", "finished", "versions", "key"})
"""Keys whose values are not results: timing, versions, time stamps, cache keys."""
IGNORED_PREFIXES = ("act_time",)
"""Key prefixes of timings (``act_time_us``, ``act_time_p99_us_std``, ...)."""


def _ignored(key: str, extra: frozenset[str]) -> bool:
    return key in IGNORED_KEYS or key in extra or key.startswith(IGNORED_PREFIXES)


def _relative(value: Any, out: str | None) -> Any:
    if out and isinstance(value, str):
        return value.replace(out, "<out>")
    return value


def differences(
    a: Any,
    b: Any,
    path: str = "",
    out_a: str | None = None,
    out_b: str | None = None,
    extra: frozenset[str] = frozenset(),
) -> Iterator[str]:
    """Yield one line per difference between ``a`` and ``b`` (JSON values), by path."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if _ignored(str(key), extra):
                continue
            where = f"{path}.{key}" if path else str(key)
            if key not in a:
                yield f"{where}: only in the second file ({b[key]!r})"
            elif key not in b:
                yield f"{where}: only in the first file ({a[key]!r})"
            else:
                yield from differences(a[key], b[key], where, out_a, out_b, extra)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}: {len(a)} entries != {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            yield from differences(x, y, f"{path}[{i}]", out_a, out_b, extra)
    else:
        x, y = _relative(a, out_a), _relative(b, out_b)
        # Exact: the same code on the same inputs gives bit-identical floats; bool vs int
        # and int vs float are differences too.
        if type(x) is not type(y) or x != y:
            yield f"{path}: {a!r} != {b!r}"


def _out_dir(data: dict[str, Any]) -> str | None:
    out = data.get("meta", {}).get("config", {}).get("out")
    return str(out) if out else None


def main(argv: Sequence[str] | None = None) -> int:
    """Compare the two files named in ``argv``; returns the exit status (0 equal, 1 not)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("first", type=Path, help="benchmark.json of the reference run")
    parser.add_argument("second", type=Path, help="benchmark.json of the run to check")
    parser.add_argument(
        "--ignore",
        action="append",
        default=[],
        metavar="KEY",
        help="another key to ignore wherever it appears (repeatable)",
    )
    args = parser.parse_args(argv)
    a = json.loads(args.first.read_text(encoding="utf-8"))
    b = json.loads(args.second.read_text(encoding="utf-8"))
    found = list(differences(a, b, "", _out_dir(a), _out_dir(b), frozenset(args.ignore)))
    for line in found:
        print(line)
    if found:
        print(f"{len(found)} difference(s)", file=sys.stderr)
        return 1
    print("identical (timings, versions and cache keys ignored)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
