"""Gymnasium's vector ``info`` of a step built once from the envs' infos, one array per key.

Gymnasium's ``VectorEnv._add_info`` merges one env's info at a time (an array per key grown env
by env: about 40 µs per env-step for the CTROCT infos, a tenth of a Coords env-step).
:func:`merge_infos` gives the same dict from all of a step's infos at once: the same keys in the
same order, each ``key`` with its ``_key`` mask, the same dtypes (the first env's value decides:
Python ``int``/``float``/``bool`` and NumPy numbers an array of that type, an ndarray an array of
its shape and dtype, anything else an object array), nested dicts recursively, ``final_obs`` an
object array (``tests/test_vector.py`` compares it with ``_add_info``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

Entries = Sequence[tuple[int, Mapping[str, Any]]]  # (env index, that env's info), in add order


def merge_infos(entries: Entries, num_envs: int) -> dict[str, Any]:
    """The vector info of ``entries`` (as ``_add_info`` of each, in order, on an empty dict)."""
    by_key: dict[str, list[tuple[int, Any]]] = {}
    for i, info in entries:
        for key, value in info.items():
            by_key.setdefault(key, []).append((i, value))
    out: dict[str, Any] = {}
    for key, items in by_key.items():
        out[key] = _array(key, items, num_envs)
        mask = np.zeros(num_envs, dtype=np.bool_)
        mask[[i for i, _ in items]] = True
        out[f"_{key}"] = mask
    return out


def _array(key: str, items: list[tuple[int, Any]], n: int) -> Any:
    first = items[0][1]
    if key == "final_obs":
        return _objects(items, n)
    if isinstance(first, dict):
        if not all(isinstance(v, dict) for _, v in items):
            raise TypeError(f"info[{key!r}] is a dict in some envs and not in others")
        return merge_infos(items, n)
    if type(first) in (int, float, bool) or issubclass(type(first), np.number):
        array = np.zeros(n, dtype=type(first))
    elif isinstance(first, np.ndarray):
        array = np.zeros((n, *first.shape), dtype=first.dtype)
    else:
        return _objects(items, n)
    array[[i for i, _ in items]] = [v for _, v in items]
    return array


def _objects(items: list[tuple[int, Any]], n: int) -> np.ndarray:
    array = np.full(n, fill_value=None, dtype=object)
    for i, value in items:  # one by one: a sequence value must stay one object
        array[i] = value
    return array
