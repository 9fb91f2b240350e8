"""Batch the benches' info dicts the Gymnasium way, in one pass per key.

The layout of ``gymnasium.vector.VectorEnv._add_info``: ``info[key]`` is an array over the
benches (numbers in an array of the first value's type, arrays stacked, anything else in an
object array), ``info["_" + key]`` a bool mask of the benches that have it, a dict value
batched recursively. Built from all benches at once instead of one bench at a time.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["batch_infos"]

_SCALARS = (int, float, bool)


_MISSING = object()


def batch_infos(infos: list[dict[str, Any] | None], n: int) -> dict[str, Any]:
    """``infos[i]``: bench i's info, or None for a bench without one this step."""
    keys: dict[str, None] = {}
    for info in infos:
        if info:
            keys.update(dict.fromkeys(info))
    dicts = [info if info is not None else {} for info in infos]
    common = set(keys).intersection(*dicts)  # the keys every bench has (the common case)
    out: dict[str, Any] = {}
    for key in keys:
        complete = key in common
        if complete:
            values = [info[key] for info in dicts]
            mask = np.ones(n, dtype=bool)
        else:
            values = [info.get(key, _MISSING) for info in dicts]
            mask = np.array([value is not _MISSING for value in values], dtype=bool)
        have = [value for value in values if value is not _MISSING] if not complete else values
        first = have[0]
        if isinstance(first, dict):
            array: Any = batch_infos([v if v is not _MISSING else None for v in values], n)
        elif key != "final_obs" and (type(first) in _SCALARS or isinstance(first, np.number)):
            if complete:
                array = np.array(values, dtype=type(first))
            else:
                array = np.zeros(n, dtype=type(first))
                array[mask] = have
        elif key != "final_obs" and isinstance(first, np.ndarray):
            array = np.zeros((n, *first.shape), dtype=first.dtype)
            array[mask] = have
        else:
            array = np.full(n, None, dtype=object)
            for i, value in enumerate(values):
                if value is not _MISSING:
                    array[i] = value
        out[key], out[f"_{key}"] = array, mask
    return out
