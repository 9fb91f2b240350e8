"""Bench files: a particular bench's numbers, each with its uncertainty and where it came from.

A bench file (JSON or TOML, chosen by the suffix) names parameters of the UFPA bench's
models by ``<group>.<field>``: ``servo.<ServoParams field>``, ``sensors.<SensorParams field>``,
``plant.rolling_resistance``. Each entry holds ``value``, ``uncertainty`` (same unit; ``null``
/ absent when not stated) and ``source`` (the log a fit took it from, or free text). Fields
not named keep the nominal bench's value. ``ballbeam fit`` writes these files;
``gymnasium.make("BallBeam-v0", bench=PATH)``, ``ballbeam bench --bench PATH`` and
``ballbeam serial --bench PATH`` read them. JSON::

    {"format": "ballbeam-bench/1", "preset": "ufpa",
     "parameters": {"servo.deadband_us": {"value": 7.6, "uncertainty": 0.8,
                                          "source": "run1.txt"}}}

TOML::

    format = "ballbeam-bench/1"
    preset = "ufpa"
    [parameters."servo.deadband_us"]
    value = 7.6
    uncertainty = 0.8
    source = "run1.txt"

Extra keys of an entry (e.g. ``"identifiable": false``, ``"note"``) are kept and ignored.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import tomllib

from ballbeam_env.checks import real
from ballbeam_env.sensors import SensorParams
from ballbeam_env.servo import ServoParams

__all__ = [
    "BenchFile",
    "FORMAT",
    "FittedValue",
    "dumps",
    "from_document",
    "load_bench",
    "resolve_bench",
    "to_document",
]

FORMAT = "ballbeam-bench/1"
_GROUPS: dict[str, type] = {"servo": ServoParams, "sensors": SensorParams}
_PLANT_FIELDS = ("rolling_resistance",)


@dataclass(frozen=True)
class FittedValue:
    """One parameter of a bench file."""

    value: float
    uncertainty: float | None = None
    """Same unit as ``value``; ``None``: not stated."""
    source: str = ""
    """The log it was fitted from, or where the number comes from."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Other keys of the entry (kept on a round trip)."""


@dataclass(frozen=True)
class BenchFile:
    """A loaded bench file: ``parameters`` by ``<group>.<field>`` name."""

    parameters: dict[str, FittedValue]
    preset: str = "ufpa"
    meta: dict[str, Any] = field(default_factory=dict)
    """Top-level keys other than ``format``, ``preset`` and ``parameters`` (kept)."""

    def __post_init__(self) -> None:
        if self.preset != "ufpa":
            raise ValueError(f"bench file preset={self.preset!r}; allowed: 'ufpa'")
        for name, fitted in self.parameters.items():
            _check_name(name)
            real(f"bench file {name}.value", fitted.value)
            if not math.isfinite(fitted.value):
                raise ValueError(f"bench file {name}.value={fitted.value!r} must be finite")
            u = fitted.uncertainty
            if u is not None and not (real(f"{name}.uncertainty", u) >= 0 and math.isfinite(u)):
                raise ValueError(f"bench file {name}.uncertainty={u!r} must be finite and >= 0")
        # Every value must be one the models accept (ValueError naming the field otherwise).
        self.servo_params()
        self.sensor_params()

    def _group(self, group: str) -> dict[str, float]:
        prefix = group + "."
        return {
            k[len(prefix) :]: v.value for k, v in self.parameters.items() if k.startswith(prefix)
        }

    def servo_params(self, base: ServoParams | None = None) -> ServoParams:
        """``base`` (default nominal) with this file's ``servo.*`` values."""
        return dataclasses.replace(base or ServoParams(), **self._group("servo"))

    def sensor_params(self, base: SensorParams | None = None) -> SensorParams:
        """``base`` (default nominal) with this file's ``sensors.*`` values."""
        return dataclasses.replace(base or SensorParams(), **self._group("sensors"))

    def rolling_resistance(self, default: float) -> float:
        """``plant.rolling_resistance``, else ``default``."""
        fitted = self.parameters.get("plant.rolling_resistance")
        value = default if fitted is None else fitted.value
        if value < 0:
            raise ValueError(f"bench file plant.rolling_resistance={value!r} must be >= 0")
        return value


def _check_name(name: str) -> None:
    group, _, field_name = name.partition(".")
    if group == "plant":
        allowed = _PLANT_FIELDS
    elif group in _GROUPS:
        nominal = _GROUPS[group]()
        # Numbers only: the switches (frame_hold, crosstalk, ...) are not a bench's numbers.
        allowed = tuple(
            f.name
            for f in dataclasses.fields(nominal)
            if not isinstance(getattr(nominal, f.name), bool)
        )
    else:
        raise ValueError(
            f"bench file parameter {name!r}: unknown group {group!r}; allowed: "
            "'servo.<ServoParams field>', 'sensors.<SensorParams field>', "
            "'plant.rolling_resistance'"
        )
    if field_name not in allowed:
        raise ValueError(f"bench file parameter {name!r}: allowed fields of {group}: {allowed}")


def _entry(name: str, raw: object) -> FittedValue:
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return FittedValue(float(raw))
    if not isinstance(raw, dict) or "value" not in raw:
        raise ValueError(f"bench file parameter {name!r}: expected a table with a 'value'")
    extra = {k: v for k, v in raw.items() if k not in ("value", "uncertainty", "source")}
    u = raw.get("uncertainty")
    return FittedValue(
        value=real(f"bench file {name}.value", raw["value"]),
        uncertainty=None if u is None else real(f"bench file {name}.uncertainty", u),
        source=str(raw.get("source", "")),
        extra=extra,
    )


def load_bench(path: str | os.PathLike[str]) -> BenchFile:
    """Read a bench file (``.json`` or ``.toml``).

    Raises
    ------
    ValueError
        For another suffix, a malformed file, an unknown parameter name or a value the
        models refuse; the message names the file and the parameter.
    OSError
        When the file cannot be read.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        if suffix == ".json":
            data = json.loads(raw.decode("utf-8"))
        elif suffix == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        else:
            raise ValueError(f"bench file {path!r}: suffix {suffix!r}; allowed: .json, .toml")
        return from_document(data)
    except (ValueError, TypeError, UnicodeDecodeError) as exc:  # JSON/TOML errors are ValueErrors
        raise ValueError(f"bench file {path!r}: {exc}") from exc


def from_document(data: object) -> BenchFile:
    """A :class:`BenchFile` from a parsed file (the JSON/TOML top-level table)."""
    if not isinstance(data, dict):
        raise ValueError("the top level must be a table")
    if data.get("format", FORMAT) != FORMAT:
        raise ValueError(f"format={data.get('format')!r}; allowed: {FORMAT!r}")
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ValueError("'parameters' must be a table")
    meta = {k: v for k, v in data.items() if k not in ("format", "preset", "parameters")}
    return BenchFile(
        {name: _entry(name, v) for name, v in params.items()},
        preset=str(data.get("preset", "ufpa")),
        meta=meta,
    )


def to_document(bench: BenchFile) -> dict[str, Any]:
    """The file's top-level table (JSON-able): :func:`from_document` reads it back."""
    return json.loads(dumps(bench, "json"))


def dumps(bench: BenchFile, fmt: str = "json") -> str:
    """The file's text, ``fmt`` ``"json"`` or ``"toml"`` (writing is the caller's: atomically)."""
    entries = {}
    for name, v in bench.parameters.items():
        entry: dict[str, Any] = {"value": v.value}
        if v.uncertainty is not None:
            entry["uncertainty"] = v.uncertainty
        entry["source"] = v.source
        entry.update(v.extra)
        entries[name] = entry
    if fmt == "json":
        doc = {"format": FORMAT, "preset": bench.preset, **bench.meta, "parameters": entries}
        return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
    if fmt != "toml":
        raise ValueError(f"fmt={fmt!r}; allowed: 'json', 'toml'")
    lines = [f"format = {_toml(FORMAT)}", f"preset = {_toml(bench.preset)}"]
    lines += [f"{k} = {_toml(v)}" for k, v in bench.meta.items()]
    for name, entry in entries.items():
        lines += ["", f"[parameters.{_toml(name)}]"]
        lines += [f"{k} = {_toml(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


def _toml(value: Any) -> str:
    """One TOML value: strings, booleans, numbers, flat lists of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return (
            repr(value)
            if math.isfinite(value)
            else ("nan" if value != value else ("inf" if value > 0 else "-inf"))
        )
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(str(value), ensure_ascii=False)  # a JSON string is a TOML basic string


def resolve_bench(
    bench: str | os.PathLike[str] | BenchFile | None,
    servo_params: ServoParams | None,
    sensor_params: SensorParams | None,
    rolling_resistance: float,
    preset: str = "ufpa",
) -> tuple[ServoParams | None, SensorParams | None, float]:
    """The env's ``bench=`` argument resolved into the parameter objects it takes.

    ``None``: everything unchanged. A path or :class:`BenchFile`: its values over
    ``servo_params`` / ``sensor_params`` (or the nominal ones) and its rolling resistance.
    """
    if bench is None:
        return servo_params, sensor_params, rolling_resistance
    if preset != "ufpa":
        raise ValueError(f"bench= is for preset='ufpa' (the UFPA bench); got preset={preset!r}")
    loaded = bench if isinstance(bench, BenchFile) else load_bench(bench)
    return (
        loaded.servo_params(servo_params),
        loaded.sensor_params(sensor_params),
        loaded.rolling_resistance(rolling_resistance),
    )
