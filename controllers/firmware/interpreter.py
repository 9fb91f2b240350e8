"""The firmware's serial command interpreter (Côrte Real (2021), Appendix A, lines 320–588).

Two entries: :meth:`SerialInterpreter.receive` takes the bytes of the serial port and returns
the firmware's printed reply, byte for byte (CR-only command end, 125-byte buffer, silence on an
unknown command, ``"<line> - Comando inválido!"`` while the report or control is off); the one
deviation there is ``n``/``d`` of 0 < v < 1, which the firmware stores as 0 and then divides by
zero or reads ``u[-1]`` with, and which this port answers as an invalid command.
:meth:`SerialInterpreter.command` is the Python API over one line. Its deviations, all
deliberate: it raises :class:`ValueError` where the firmware prints
"Comando inválido!" (and also for an unknown command, which the firmware silently ignores —
no ``case`` matches at line 352 — and for a line over 125 characters, which the firmware
executes truncated *and* flags); :meth:`SerialInterpreter.command` takes one line without the
serial terminator (the firmware ends a command on ``'\\r'`` only: line 326's
``!(c == '\\r') || (c == '\\n')`` appends a CRLF's ``'\\n'`` to the next command, which then
is not recognised); the interpreter runs after the frame's overflow (line 322's ``while`` has
an empty body), which only shifts the next window in time and is not modelled. The
interpreter's own quirks are items 6 and 11–13 of :mod:`controllers.firmware`'s list.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.firmware.avr import (
    COMMAND_BUFFER_SIZE,
    F32,
    HUNDRED,
    MILLION,
    THOUSAND,
    print_float,
    to_float,
)
from controllers.firmware.params import COMMAND_RANGES, TUNABLES, FirmwareParams, Tunable
from controllers.firmware.predictor import PDPredictor
from controllers.firmware.reference import ReferenceGenerator

__all__ = ["InvalidCommand", "SerialInterpreter", "UnknownCommand"]

CRLF = "\r\n"  # Serial.println's line end
INVALID_REPLY = " - Comando inválido!"  # line 583, after the echoed command buffer


class InvalidCommand(ValueError):
    """A line the firmware answers with "<line> - Comando inválido!" (lines 580–584)."""


class UnknownCommand(ValueError):
    """A line whose command matches none of the 17 (line 352): the firmware says nothing."""


_HELP = """
Descrição dos comandos

status: exibe os valores definidos para os parâmetros
report: liga ou desliga o relatório do processo
offset: define a largura de pulso para barra na horizontal (µs)
n: define o número de elementos ativos no filtro de média móvel
d: define o número de ciclos de atraso do sistema
ke: define o ganho do filtro estimador
Kp: define o ganho proporcional
Kd: define o ganho derivativo
fd: define a constante do filtro derivativo
bM: define a compensação máxima de folga nas engrenagens (°)
bB: define a banda de compensação de folga nas engrenagens (mm)
tR: define a taxa de compensação de torque (°/m)
xr: define uma posição de referência fixa para esfera (mm)
wave: define um formato de onda para o sinal de referência, sendo:
    1 - Senoidal
    2 - Quadrada
    3 - Triangular
    4 - Dente de serra
peak: define a amplitude de pico do sinal de referência (mm)
period: define o período do sinal de referência (s)
"""  # lines 356–379

_WAVE_NAMES = {1: " - senoidal", 2: " - quadrada", 3: " - triangular", 4: " - dente de serra"}


class SerialInterpreter:
    """The interpreter's commands, mixed into :class:`~controllers.firmware.FirmwareLoop`.

    It reads and sets the loop's state: the current values ``_params``, the reference
    generator ``reference``, the core ``core`` and the ``report`` and ``control`` flags.
    """

    _params: FirmwareParams
    reference: ReferenceGenerator
    core: PDPredictor
    report: bool
    control: bool
    _command_buffer: bytearray
    _command_error: bool

    def command(self, line: str) -> str:
        """Run one interpreter command line, e.g. ``"Kp 0.5"``, between two cycles.

        Parsed as lines 339–351: the command is the text before the first space (exact,
        case-sensitive), the parameter the rest, read with ``String.toFloat`` (its leading
        number, else 0.0). A trailing ``"\\r\\n"``, ``"\\r"`` or ``"\\n"`` is dropped.

        Returns
        -------
        str
            What the firmware prints in reply (the echo of the new value is printed only if
            ``!report || !control``, e.g. line 419); ``""`` if nothing.

        Raises
        ------
        InvalidCommand
            Where the firmware would answer "Comando inválido!" (a value out of range, or a
            line over 125 characters); the message names the tunable and its allowed range.
        UnknownCommand
            For an unknown command (which the firmware ignores silently). Both are
            :class:`ValueError`; nothing changes. :meth:`receive` is the firmware's own
            byte-level behaviour (replies, silence, the error marker).
        """
        if line.endswith("\r\n"):
            line = line[:-2]
        elif line.endswith(("\r", "\n")):
            line = line[:-1]
        if len(line) > COMMAND_BUFFER_SIZE:
            raise InvalidCommand(
                f"command line of {len(line)} characters; the firmware's buffer holds "
                f"{COMMAND_BUFFER_SIZE} (line 324) and answers 'Comando inválido!'"
            )
        return self._execute(line)

    def reset_serial(self) -> None:
        """Empty the command buffer and clear the error marker (power-on, lines 587–588)."""
        self._command_buffer = bytearray()
        self._command_error = False

    def receive(self, data: bytes) -> bytes:
        """Bytes from the serial port, as the firmware reads them (lines 323–588); its reply.

        The byte-level interpreter, quirks kept: a command ends at ``\\r`` only; any other
        byte, ``\\n`` included (line 326's condition is true for it), joins the buffer, so
        a CR LF line end puts its ``\\n`` at the head of the *next* command, which then
        matches nothing and gets no reply. Past 125 bytes (line 324) bytes are dropped and
        the error marker is set: the truncated command still runs, then is flagged. An
        unknown command gets no reply. With the report off or control off (line 580) an
        invalid one is echoed with ``" - Comando inválido!"``; with both on, nothing.
        Bytes after the last ``\\r`` stay in the buffer for the next call.

        Returns
        -------
        bytes
            What the firmware prints, UTF-8 (the listing's ``F()`` strings), CR LF line ends.
        """
        buffer = self._command_buffer
        out = bytearray()
        for byte in data:
            if byte != 0x0D:  # line 326
                if len(buffer) < COMMAND_BUFFER_SIZE:  # line 327
                    buffer.append(byte)
                else:
                    self._command_error = True  # line 330
                continue
            # Latin-1 keeps one character per byte: the echo returns the bytes received.
            line = buffer.decode("latin-1")
            error = self._command_error
            reply = ""
            try:
                reply = self._execute(line)
            except UnknownCommand:
                pass  # line 352: no case matches
            except InvalidCommand:
                error = True
            if reply:  # println: CR LF (help's and status's last blank line: 379, 409)
                out += (reply.replace("\n", CRLF) + CRLF).encode("utf-8")
            if (not self.report or not self.control) and error:  # lines 580–585
                out += bytes(buffer) + (INVALID_REPLY + CRLF).encode("utf-8")
            self._command_error = False  # line 586
            buffer.clear()  # line 587
        return bytes(out)

    def _execute(self, line: str) -> str:
        """Lines 339–579 on one command buffer (no terminator stripped)."""
        space = line.find(" ")  # line 339
        name, parameter = (line, "") if space == -1 else (line[:space], line[space + 1 :])
        value = to_float(parameter)  # line 351
        if name == "help":  # lines 354–380
            self.report = False
            return _HELP
        if name == "status":  # lines 382–410
            self.report = False
            return self._status()
        if name == "report":  # lines 412–414
            self.report = not self.report
            return ""
        if name not in TUNABLES:
            raise UnknownCommand(
                f"unknown command {name!r} in {line!r} (the firmware ignores it: no case "
                f"matches, line 352); commands: help, status, report, {', '.join(TUNABLES)}"
            )
        self._set_tunable(TUNABLES[name], value, line)
        return self._status_line(name) if (not self.report or not self.control) else ""

    def _set_tunable(self, tunable: Tunable, value: np.float32, line: str) -> None:
        name = tunable.name
        v = float(value)
        allowed = COMMAND_RANGES.get(name, tunable)
        if not allowed.contains(v):
            raise InvalidCommand(
                f"{line!r}: {name} = {v:g} is out of range; allowed: {allowed.range_text()} "
                f"({tunable.source}); the firmware answers '{line} - Comando inválido!'"
            )
        new: float | int
        if name in ("n", "d", "wave", "offset"):
            new = int(v)  # byte/int assignment or (unsigned int) cast: truncation
            if new == 0 and name in ("n", "d"):
                raise InvalidCommand(
                    f"{line!r}: {name} = {v:g} truncates to 0; the firmware accepts it and then "
                    + ("divides by n = 0 (line 254)" if name == "n" else "reads u[-1] (line 259)")
                    + f"; allowed here: an integer part ≥ 1, {tunable.range_text()}"
                )
        elif name == "ke":
            new = float(value / HUNDRED)  # line 453: ke = commandValue / 1e2
        else:
            new = v
        changes: dict[str, float | int] = {tunable.field: new}
        if name == "xr":
            changes["wave"] = 0  # a fixed reference (help, line 371; status, line 397)
        params = dataclasses.replace(self._params, **changes)
        self._params = params
        if name in ("wave", "peak"):
            self.reference.configure(params)
        elif name == "xr":
            self.reference.configure(params)
            self.reference.xr = F32(params.xr_mm) / THOUSAND
        elif name == "period":
            self.reference.set_period(params.reference_period)  # lines 569–571
        else:
            # Only fd recomputes kd (line 485); Kd does not (line 473, quirk 6).
            self.core.configure(params, recompute_kd=name == "fd")

    def _status_line(self, name: str) -> str:
        """The echo of one tunable, as the status prints it (lines 387–407)."""
        p, core, ref = self._params, self.core, self.reference
        if name == "offset":
            return f"offset..: {core._servo_offset // 2}µs"  # int(servoOffset/2)
        if name == "n":
            return f"n.....: {p.n} elementos"
        if name == "d":
            return f"d.....: {p.d} ciclos"
        if name == "wave":
            return f"wave....: {ref.wave}{_WAVE_NAMES.get(ref.wave, '')}"
        # The float lines: label, the value the firmware holds, digits printed, unit.
        label, value, digits, unit = {
            "ke": ("ke.....: ", core._ke * HUNDRED, 1, "%"),
            "Kp": ("Kp.....: ", p.Kp, 2, ""),
            "Kd": ("Kd.....: ", p.Kd, 2, ""),
            "fd": ("fd.....: ", p.fd, 2, ""),
            "bM": ("bM.....: ", core._backlash_max, 1, "°"),
            "bB": ("bB.....: ", core._backlash_band * THOUSAND, 0, "mm"),
            "tR": ("tR.....: ", core._torque_ratio, 2, "°/m"),
            "xr": ("xr.....: ", ref.xr * THOUSAND, 0, "mm"),
            "peak": ("peak....: ", ref.peak * THOUSAND, 0, "mm"),
            "period": ("period..: ", F32(ref.Tr) / MILLION, 0, "s"),
        }[name]
        return f"{label}{print_float(value, digits)}{unit}"

    def _status(self) -> str:
        """Lines 384–409."""
        names = ["offset", "n", "d", "ke", "Kp", "Kd", "fd", "bM", "bB", "tR"]
        names += ["xr"] if self.reference.wave == 0 else ["wave", "peak", "period"]
        return "\nStatus\n\n" + "\n".join(self._status_line(n) for n in names) + "\n"
