"""A PPO MLP policy's numbers as C: int8 weights in flash, fixed-point activations."""

from __future__ import annotations

from typing import Any


def mlp_definitions(policy: Any) -> tuple[list[str], list[str], dict[str, Any]]:
    raise ValueError("export-c: MLP export not written yet")
