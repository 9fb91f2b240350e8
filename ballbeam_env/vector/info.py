"""Batch the benches' info dicts the Gymnasium way, in one pass per key.

The layout of ``gymnasium.vector.VectorEnv._add_info``: ``info[key]`` is an array over the
benches (numbers in an array of the first value's type, arrays stacked, anything else in an
object array), ``info["_" + key]`` a bool mask of the benches that have it, a dict value
batched recursively. Built from all benches at once instead of one bench at a time.
"""

from __future__ import annotations

from operator import itemgetter
from typing import Any

import numpy as np

__all__ = ["batch_infos"]

_SCALARS = (int, float, bool)


_MISSING = object()


def batch_infos(infos: list[dict[str, Any] | None], n: int) -> dict[str, Any]:
    """``infos[i]``: bench i's info, or None for a bench without one this step."""
    head = infos[0] if infos else None
    if head and all(info is not None and info.keys() == head.keys() for info in infos):
        # The common case: every bench has the same keys. One pass over the benches.
        keys = list(head)
        if len(keys) == 1:
            columns: Any = [[info[keys[0]] for info in infos]]  # type: ignore[index]
        else:
            columns = zip(*map(itemgetter(*keys), infos), strict=True)
        out: dict[str, Any] = {}
        for key, values in zip(keys, columns, strict=True):
            out[key] = _column(key, list(values), None, n)
            out[f"_{key}"] = np.ones(n, dtype=bool)
        return out
    keys_seen: dict[str, None] = {}
    for info in infos:
        if info:
            keys_seen.update(dict.fromkeys(info))
    dicts = [info if info is not None else {} for info in infos]
    common = set(keys_seen).intersection(*dicts)  # the keys every bench has
    out = {}
    for key in keys_seen:
        if key in common:
            values = [info[key] for info in dicts]
            mask = np.ones(n, dtype=bool)
            out[key] = _column(key, values, None, n)
        else:
            values = [info.get(key, _MISSING) for info in dicts]
            mask = np.array([value is not _MISSING for value in values], dtype=bool)
            out[key] = _column(key, values, mask, n)
        out[f"_{key}"] = mask
    return out


def _column(key: str, values: list[Any], mask: np.ndarray | None, n: int) -> Any:
    """One key's values over the benches as an array (``mask``: the benches that have it, None
    for all; the others' values are ``_MISSING``)."""
    complete = mask is None
    have = values if complete else [value for value in values if value is not _MISSING]
    first = have[0]
    if isinstance(first, dict):
        return batch_infos([v if v is not _MISSING else None for v in values], n)
    if key != "final_obs" and (type(first) in _SCALARS or isinstance(first, np.number)):
        if complete:
            return np.array(values, dtype=type(first))
        array = np.zeros(n, dtype=type(first))
        array[mask] = have
        return array
    if key != "final_obs" and isinstance(first, np.ndarray):
        array = np.zeros((n, *first.shape), dtype=first.dtype)
        array[np.ones(n, dtype=bool) if complete else mask] = have
        return array
    array = np.full(n, None, dtype=object)
    for i, value in enumerate(values):
        if value is not _MISSING:
            array[i] = value
    return array
