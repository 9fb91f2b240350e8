"""A saved firmware log read back: report lines, status blocks, replies, and what went wrong.

A log is what a serial monitor or a pyserial script saved of the bench's output (Côrte Real
(2021), the listing's report, lines 308–317, and interpreter replies, lines 354–584), with or
without a timestamp in front of each line: ``12:01:02.345 -> …`` (Arduino's serial monitor),
``[12.345] …``, an ISO date-time, or a number of seconds. Nothing in it raises: every line is
classified and counted, and :attr:`ParsedLog.notes` says what was found.

- A *report* line is eight fields ``xr xt y x xp 225 -225 theta`` in the firmware's formats
  (xr without decimals, xt and y with two, x, xp and theta with one).
- A *truncated* line is a report line cut short or run into the next; a *garbage* line is
  anything else unrecognised. Either, inside a run of report lines, stands for one lost cycle
  (its values NaN), so the 20 ms timing of the rest is kept.
- ``status`` blocks and the interpreter's echoes (``Kp.....: 0.50``) set the firmware's
  settings from that point; ``… - Comando inválido!`` and the help text are noted and skipped.
- Any such reply, or a timestamp gap of more than 1.5 cycles, ends a *segment* of consecutive
  report lines: the report was switched off (``report``, ``status``, ``help``) or lines were
  lost. Each segment carries the settings in force; a reference changed by ``xr``, ``wave``,
  ``peak`` or ``period`` is a new segment with its own settings.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from controllers.firmware import TUNABLES, FirmwareParams

__all__ = ["COLUMNS", "ParsedLog", "Segment", "default_settings", "firmware_params", "parse_log"]

COLUMNS = ("xr", "xt", "y", "x", "xp", "theta")
"""The report's variable columns (the constants 225 and −225 dropped), mm and °."""
_DECIMALS = (0, 2, 2, 1, 1, None, None, 1)  # printFloat digits per field (lines 309–316)
_NUMBER = {d: re.compile(rf"^-?\d+\.\d{{{d}}}$" if d else r"^-?\d+$") for d in (0, 1, 2)}
_TIMESTAMP = re.compile(
    r"^\s*(?:"
    r"(?P<hms>\d{1,2}:\d{2}:\d{2}(?:[.,]\d+)?)\s*(?:->)?"  # 12:01:02.345 -> (serial monitor)
    r"|\[(?P<bracket>[0-9.:]+)\]"  # [12.345]
    r"|(?P<iso>\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}(?:[.,]\d+)?)\S*"  # ISO date-time
    r")\s*"
)
# Status and echo lines (lines 387–407, 421–574): label of dots, ": ", the value.
_SETTING = re.compile(r"^(?P<name>[A-Za-z]+)\.*: (?P<value>-?\d+(?:\.\d+)?)")
_HELP_START = "Descrição dos comandos"
_INVALID = " - Comando inválido!"
_GAP_CYCLES = 1.5
CYCLE_S = 0.020


@dataclass
class Segment:
    """Consecutive report cycles under one set of settings."""

    data: np.ndarray
    """(n, 6) float: :data:`COLUMNS` per cycle; NaN rows for lost cycles."""
    settings: dict[str, float]
    """The firmware's tunables in force (command names; the listing's defaults unless a
    status block or an echo in the log said otherwise)."""
    first_line: int
    """1-based line number of the segment's first report line."""
    times: np.ndarray | None = None
    """Timestamps, s (when the log had them), NaN for lost cycles."""

    def column(self, name: str) -> np.ndarray:
        return self.data[:, COLUMNS.index(name)]

    @property
    def cycles(self) -> int:
        return len(self.data)

    @property
    def lost(self) -> int:
        return int(np.isnan(self.data[:, 0]).sum())


@dataclass
class ParsedLog:
    """What :func:`parse_log` found."""

    segments: list[Segment]
    counts: dict[str, int]
    """Lines by kind: report, truncated, garbage, setting, invalid_reply, help, blank, other."""
    notes: list[str] = field(default_factory=list)
    settings_seen: bool = False
    """Whether a status block or an echo gave settings (else the firmware's defaults)."""

    @property
    def report_cycles(self) -> int:
        return sum(s.cycles - s.lost for s in self.segments)


def default_settings() -> dict[str, float]:
    """The firmware's tunables at power-on, as the status prints them (``ke`` in %)."""
    p = FirmwareParams()
    out = {name: float(getattr(p, t.field)) for name, t in TUNABLES.items()}
    out["ke"] = out["ke"] * 100.0  # the status prints percent (line 390)
    return out


def _timestamp(match: re.Match[str]) -> float | None:
    text = match.group("hms") or match.group("bracket") or match.group("iso")
    if text is None:
        return None
    text = text.replace(",", ".")
    if match.group("iso"):
        text = text[11:]
    parts = text.split(":")
    try:
        seconds = 0.0
        for part in parts:
            seconds = seconds * 60.0 + float(part)
        return seconds
    except ValueError:
        return None


def _split_stamp(line: str) -> tuple[str, float | None]:
    """The line without its timestamp, and the timestamp in s (None: there was none)."""
    match = _TIMESTAMP.match(line)
    if match and match.end() > 0 and match.group(0).strip():
        return line[match.end() :], _timestamp(match)
    tokens = line.split()
    # A leading number of seconds: nine numeric tokens with 225 -225 at 6–7 of the last eight.
    if len(tokens) == 9 and tokens[6:8] == ["225", "-225"]:
        try:
            return line.split(None, 1)[1], float(tokens[0])
        except ValueError:
            pass
    return line, None


def _report(text: str) -> list[float] | None | str:
    """Eight report fields as six floats; ``"truncated"`` for a cut or run-on report line."""
    tokens = text.split()
    if len(tokens) == 8 and tokens[5:7] == ["225", "-225"]:
        if all(d is None or _NUMBER[d].match(t) for t, d in zip(tokens, _DECIMALS, strict=True)):
            return [float(tokens[i]) for i in (0, 1, 2, 3, 4, 7)]
        return "truncated"
    # Cut short (fewer fields, or the last one cut) or two lines run together.
    numeric = all(re.fullmatch(r"-?\d*\.?\d*", t) for t in tokens) and tokens
    if numeric and (len(tokens) < 8 or "225" in tokens):
        return "truncated"
    return None


def parse_log(text: str) -> ParsedLog:
    """Read a saved log (never raises on its content; see the module's description)."""
    counts = dict.fromkeys(
        ("report", "truncated", "garbage", "setting", "invalid_reply", "help", "blank", "other"),
        0,
    )
    notes: list[str] = []
    settings = default_settings()
    settings_seen = False
    segments: list[Segment] = []
    rows: list[list[float]] = []
    stamps: list[float] = []
    seg_settings = dict(settings)
    first = 0
    in_help = False

    def close() -> None:
        nonlocal rows, stamps
        while rows and np.isnan(rows[-1][0]):  # lost cycles at the end are not cycles
            rows.pop()
            stamps.pop()
        if rows:
            times = np.array(stamps) if not np.all(np.isnan(stamps)) else None
            segments.append(Segment(np.array(rows), dict(seg_settings), first, times))
        rows, stamps = [], []

    text = text.replace("\r\n", "\n").replace("\r", "\n")
    for number, raw in enumerate(text.split("\n"), start=1):
        if "\x00" in raw or any(ord(c) < 32 and c not in "\t" for c in raw):
            counts["garbage"] += 1
            if rows:
                rows.append([np.nan] * 6)
                stamps.append(np.nan)
            continue
        body, stamp = _split_stamp(raw)
        body = body.strip()
        if not body:
            counts["blank"] += 1
            continue
        report = _report(body)
        if isinstance(report, list):
            counts["report"] += 1
            t = np.nan if stamp is None else stamp
            if rows and stamp is not None and np.isfinite(stamps[-1] if stamps else np.nan):
                gap = (stamp - stamps[-1]) / CYCLE_S
                if gap > _GAP_CYCLES + 1 or gap < 0:
                    notes.append(f"line {number}: a gap of {gap:.1f} cycles: a new segment")
                    close()
            if not rows:
                first = number
                seg_settings = dict(settings)
            rows.append(report)
            stamps.append(t)
            in_help = False
            continue
        if report == "truncated":
            counts["truncated"] += 1
            if rows:
                rows.append([np.nan] * 6)
                stamps.append(np.nan)
            continue
        if body.startswith(_HELP_START):
            in_help = True
            counts["help"] += 1
            close()
            continue
        if body.endswith(_INVALID):
            counts["invalid_reply"] += 1
            notes.append(f"line {number}: the firmware refused {body[: -len(_INVALID)]!r}")
            close()
            continue
        match = _SETTING.match(body)
        if match and match.group("name") in TUNABLES:
            counts["setting"] += 1
            close()
            name, value = match.group("name"), float(match.group("value"))
            settings[name] = value
            if name == "xr":
                settings["wave"] = 0.0
            settings_seen = True
            in_help = False
            continue
        if body == "Status" or in_help:
            counts["help" if in_help else "setting"] += 1
            close()
            continue
        counts["garbage"] += 1
        if rows:
            rows.append([np.nan] * 6)
            stamps.append(np.nan)
    close()
    segments = [piece for seg in segments for piece in _split_reference(seg, notes)]
    for kind in ("truncated", "garbage"):
        if counts[kind]:
            notes.append(f"{counts[kind]} {kind} line(s) skipped (each a lost cycle in a run)")
    if len(segments) > 1:
        notes.append(f"{len(segments)} segments (report switched off and on, or lines lost)")
    keys = (
        [
            k
            for k in TUNABLES
            if any(s.settings.get(k) != segments[0].settings.get(k) for s in segments)
        ]
        if segments
        else []
    )
    if keys:
        notes.append(f"settings change between segments: {', '.join(keys)}")
    if not settings_seen:
        notes.append("no status block: the firmware's defaults are assumed")
    return ParsedLog(segments, counts, notes, settings_seen)


def firmware_params(settings: dict[str, float]) -> FirmwareParams:
    """The :class:`FirmwareParams` a segment's settings describe (``ke`` from percent)."""
    tunables = dict(settings)
    tunables["ke"] = tunables["ke"] / 100.0
    for name in ("n", "d", "wave", "offset"):
        tunables[name] = int(tunables[name])
    return FirmwareParams().with_tunables(**tunables)


def _split_reference(seg: Segment, notes: list[str]) -> list[Segment]:
    """A square-wave segment cut where the reference's amplitude changes (a ``peak`` or ``xr``
    command while the report was on: the firmware then echoes nothing, line 559)."""
    if int(seg.settings.get("wave", 2)) != 2:
        return [seg]
    level = np.abs(seg.column("xr"))
    known = np.flatnonzero(np.isfinite(level))
    changes = known[1:][level[known[1:]] != level[known[:-1]]]
    pieces, start = [], 0
    for at in changes:
        notes.append(
            f"line {seg.first_line + at}: the square's amplitude changes "
            f"({level[known[known < at][-1]]:g} → {level[at]:g} mm): a new segment"
        )
        pieces.append((start, at))
        start = at
    pieces.append((start, seg.cycles))
    out = []
    for a, b in pieces:
        settings = dict(seg.settings)
        values = level[a:b][np.isfinite(level[a:b])]
        if a > 0 and values.size:
            settings["peak"] = float(values[0])
        times = None if seg.times is None else seg.times[a:b]
        out.append(Segment(seg.data[a:b], settings, seg.first_line + a, times))
    return out
