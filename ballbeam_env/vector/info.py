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


def batch_infos(infos: list[dict[str, Any] | None], n: int) -> dict[str, Any]:
    """``infos[i]``: bench i's info, or None for a bench without one this step."""
    keys: dict[str, None] = {}
    for info in infos:
        if info:
            keys.update(dict.fromkeys(info))
    out: dict[str, Any] = {}
    for key in keys:
        have = [i for i, info in enumerate(infos) if info is not None and key in info]
        values = [infos[i][key] for i in have]  # type: ignore[index]
        first = values[0]
        if isinstance(first, dict):
            nested: list[dict[str, Any] | None] = [None] * n
            for i, value in zip(have, values, strict=True):
                nested[i] = value
            array: Any = batch_infos(nested, n)
        elif key != "final_obs" and (type(first) in _SCALARS or isinstance(first, np.number)):
            array = np.zeros(n, dtype=type(first))
            array[have] = values
        elif key != "final_obs" and isinstance(first, np.ndarray):
            array = np.zeros((n, *first.shape), dtype=first.dtype)
            array[have] = values
        else:
            array = np.full(n, None, dtype=object)
            for i, value in zip(have, values, strict=True):
                array[i] = value
        mask = np.zeros(n, dtype=bool)
        mask[have] = True
        out[key], out[f"_{key}"] = array, mask
    return out
