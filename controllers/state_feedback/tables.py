"""Nascimento (2021)'s designs, the numbers it prints and its readings, beside simulation.

:data:`NASCIMENTO_DESIGNS` holds its three pole sets (§5.2) and nine Q/R rows (§5.3, Tables
2–4) with the gains and eigenvalues it prints and what it reads off its figures.
:func:`nascimento_response_table` simulates every closed loop exactly (with and without the
§5.1 observer), scores it with :func:`ballbeam_env.metrics.step_metrics` and sets it beside
those readings; the ``*_markdown`` functions format the tables of ``docs/nascimento2021.md``
(``scripts/nascimento_tables.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ballbeam_env.metrics import step_metrics
from controllers.state_feedback.design import (
    lqr_gain,
    observer_gain,
    paper_reference_gain,
    place_gain,
)
from controllers.state_feedback.linear import closed_loop, simulate_step
from controllers.state_feedback.plants import linear_model

__all__ = [
    "NASCIMENTO_DESIGNS",
    "NASCIMENTO_OBSERVER_POLES",
    "NASCIMENTO_PRINTED_OBSERVER_GAIN",
    "NASCIMENTO_SPEC",
    "NascimentoDesign",
    "NascimentoRow",
    "NascimentoSpec",
    "design_gain",
    "gains_markdown",
    "lqr_markdown",
    "nascimento_response_table",
    "response_table_markdown",
]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class NascimentoSpec:
    """Performance requirements of Nascimento (2021) §5.2 and §5.3."""

    overshoot: float = 0.10
    """"Máximo sobressinal inferior a 10 %" (§5.2; §5.3)."""
    settling_time: float = 4.0
    """"Tempo de acomodação inferior a 4 segundos", s (§5.2; §5.3)."""
    band: float = 0.02
    """Settling band: the paper says "normally 2 % to 5 %" (§5.2) without choosing; 2 % here,
    5 % also tabulated."""


NASCIMENTO_SPEC = NascimentoSpec()

NASCIMENTO_OBSERVER_POLES: tuple[float, ...] = (-8.0, -8.0, -10.0, -10.0)
"""Observer poles of Nascimento (2021) §5.1 (script ``Polos2``)."""

NASCIMENTO_PRINTED_OBSERVER_GAIN: tuple[str, ...] = ("36", "484", "-411", "-913.35")
"""Ke as §5.1 prints it (strings, so tests can take the tolerance from the printed digits)."""


@dataclass(frozen=True)
class NascimentoDesign:
    """One closed loop of Nascimento (2021), with what the paper prints and reads about it."""

    key: str
    """Short name used in tables."""
    method: Literal["place", "lqr"]
    source: str
    """Where the paper has it."""
    poles: tuple[complex, ...] = ()
    """Pole placement: the requested eigenvalues of A − BK."""
    q_diag: tuple[float, ...] = ()
    """LQR: diagonal of Q."""
    r: float = math.nan
    """LQR: R."""
    printed_gain: tuple[str, ...] = ()
    """K as the paper prints it (§5.2), strings to keep the printed digits."""
    printed_eigenvalues: tuple[str, ...] = ()
    """Closed-loop eigenvalues as Tables 2–4 print them (Python complex literals)."""
    read_overshoot: float | None = None
    """The paper's reading of the overshoot off its figure, fraction; None if it gives none."""
    read_overshoot_text: str = ""
    """Its words (translated)."""
    read_settling_time: float | None = None
    """The paper's reading of the settling time off its figure, s."""
    read_settling_text: str = ""
    paper_meets_specs: bool = False
    """The paper's own verdict on the specifications (Mp < 10 %, ts < 4 s)."""


def _design(
    method: Literal["place", "lqr"],
    source: str,
    key: str,
    read: tuple[float | None, str, float, str],
    meets: bool,
    **design: object,
) -> NascimentoDesign:
    mp, mp_text, ts, ts_text = read
    return NascimentoDesign(
        key=key,
        method=method,
        source=source,
        read_overshoot=mp,
        read_overshoot_text=mp_text,
        read_settling_time=ts,
        read_settling_text=ts_text,
        paper_meets_specs=meets,
        **design,  # type: ignore[arg-type]
    )


_Q1 = (1.0, 0.0, 0.0, 0.0)
_Q2 = (1.0, 0.0, 1.0, 0.0)
_Q3 = (1.0, 1.0, 1.0, 1.0)
_PRACTICALLY_ZERO = "practically zero"
_TABLE4_MP = "< 10 % (stated met)"
_TABLE4_TS = "≈ 6 s (one reading, whole figure)"

# fmt: off
_PLACE_ROWS = (
    # key, where, poles, printed K, Mp read, its words, ts read, its words, specs met
    ("place-1", "Eq. 5.1, Fig. 14", (-0.5 + 1j, -0.5 - 1j, -1 + 2j, -1 - 2j),
     ("-0.892", "-1.07", "8.25", "3"), 0.28, "≈ 28 %", 9.0, "≈ 9 s", False),
    ("place-2", "Eq. 5.3, Fig. 15", (-2 + 1j, -2 - 1j, -3 + 2j, -3 - 2j),
     ("-9.276", "-11.70", "42", "10"), 0.0, _PRACTICALLY_ZERO, 4.5, "≈ 4.5 s", False),
    ("place-3", "Eq. 5.5, Fig. 16", (-4.5 + 1j, -4.5 - 1j, -6 + 2j, -6 - 2j),
     ("-121.30", "-87.77", "169.25", "21"), 0.0, _PRACTICALLY_ZERO, 3.0, "≈ 3 s", True),
)
_LQR_ROWS = (
    # key, where, Q, R, printed eigenvalues, Mp read, its words, ts read, its words, specs met
    ("lqr-Q1-R0.002", "Table 2, Fig. 18", _Q1, 0.002,
     ("-1.35+3.27j", "-1.35-3.27j", "-3.27+1.35j", "-3.27-1.35j"),
     0.06, "≈ 6 %", 4.0, "4 s", True),
    ("lqr-Q1-R1.002", "Table 2, Fig. 18 (blue)", _Q1, 1.002,
     ("-0.62+1.50j", "-0.62-1.50j", "-1.50+0.62j", "-1.50-0.62j"),
     None, "not read", 6.0, "≈ 6 s", False),
    ("lqr-Q1-R1.502", "Table 2, Fig. 18 (green)", _Q1, 1.502,
     ("-0.59+1.42j", "-0.59-1.42j", "-1.42+0.59j", "-1.42-0.59j"),
     None, "not read", 6.0, "≈ 6 s", False),
    ("lqr-Q2-R0.002", "Table 3, Fig. 19", _Q2, 0.002,
     ("-3.25+3.25j", "-3.25-3.25j", "-1.93+1.93j", "-1.93-1.93j"),
     0.025, "≈ 2.5 %", 4.0, "close to 4 s", True),
    ("lqr-Q2-R1.002", "Table 3, Fig. 19 (blue)", _Q2, 1.002,
     ("-0.65+1.50j", "-0.65-1.50j", "-1.50+0.65j", "-1.50-0.65j"),
     None, "not read", 6.5, "≈ 6.5 s", False),
    ("lqr-Q2-R1.502", "Table 3, Fig. 19 (green)", _Q2, 1.502,
     ("-0.61+1.42j", "-0.61-1.42j", "-1.42+0.61j", "-1.42-0.61j"),
     None, "not read", 6.5, "≈ 6.5 s", False),
    ("lqr-Q3-R0.002", "Table 4, Fig. 20", _Q3, 0.002,
     ("-22.34", "-1.00", "-1.87+1.88j", "-1.87-1.88j"),
     None, _TABLE4_MP, 6.0, _TABLE4_TS, False),
    ("lqr-Q3-R1.002", "Table 4, Fig. 20", _Q3, 1.002,
     ("-1.88", "-1.01", "-0.98+1.65j", "-0.98-1.65j"),
     None, _TABLE4_MP, 6.0, _TABLE4_TS, False),
    ("lqr-Q3-R1.502", "Table 4, Fig. 20", _Q3, 1.502,
     ("-1.71", "-1.01", "-0.90+1.57j", "-0.90-1.57j"),
     None, _TABLE4_MP, 6.0, _TABLE4_TS, False),
)
# fmt: on

NASCIMENTO_DESIGNS: tuple[NascimentoDesign, ...] = tuple(
    [
        _design("place", f"§5.2 {where}", key, tuple(read), meets, poles=poles, printed_gain=gain)
        for key, where, poles, gain, *read, meets in _PLACE_ROWS
    ]
    + [
        _design(
            "lqr", f"§5.3 {where}", key, tuple(read), meets, q_diag=q, r=r, printed_eigenvalues=eig
        )
        for key, where, q, r, eig, *read, meets in _LQR_ROWS
    ]
)
"""Nascimento (2021)'s twelve designs. Readings are the paper's words about its figures (§5.2,
§5.3): "em torno de" = ≈. For Table 2–3's blue/green lines and Table 4 the paper only says the
settling requirement fails, so it reads no overshoot for them (Table 4: overshoot met)."""


def design_gain(design: NascimentoDesign, A: ArrayLike, B: ArrayLike) -> Matrix:
    """The gain K (shape (1, n)) of one of :data:`NASCIMENTO_DESIGNS` on the plant (A, B)."""
    if design.method == "place":
        return place_gain(A, B, design.poles)
    K, _ = lqr_gain(A, B, np.diag(design.q_diag), design.r)
    return K


@dataclass(frozen=True)
class NascimentoRow:
    """One line of the response table: a simulated loop beside the paper's reading."""

    key: str
    source: str
    observer: bool
    """True: the controller feeds back the observer's estimate (Ke of §5.1), x̂(0) = x(0) = 0."""
    overshoot: float
    """Simulated M_p, fraction."""
    settling_time_2: float
    """Simulated 2 % settling time, s after the step."""
    settling_time_5: float
    """Simulated 5 % settling time, s after the step."""
    settling_on_axis: float
    """t_step + 2 % settling time: where it lies on the time axis of a plot whose step is at
    t_step (Nascimento (2021)'s figures: 1 s)."""
    meets_specs: bool
    """Simulated Mp < 10 % and 2 % settling < 4 s."""
    read_overshoot: float | None
    read_overshoot_text: str
    read_settling_time: float | None
    read_settling_text: str
    paper_meets_specs: bool
    settling_reading_minus_axis: float | None
    """The paper's settling reading minus ``settling_on_axis``, s: how far the reading is from
    the 2 % settling instant on a plot whose step is at t_step."""
    note: str
    """Where the overshoot reading or the verdict on the specs disagrees."""


def _note(design: NascimentoDesign, mp: float, ts2: float) -> str:
    parts: list[str] = []
    if design.read_overshoot is not None and abs(mp - design.read_overshoot) > 0.02:
        parts.append(f"Mp read {100 * design.read_overshoot:.1f} % vs {100 * mp:.1f} % simulated")
    verdict = mp < NASCIMENTO_SPEC.overshoot and ts2 < NASCIMENTO_SPEC.settling_time
    if verdict != design.paper_meets_specs:
        parts.append(
            "verdict differs: the simulation "
            + ("meets" if verdict else "fails")
            + " the specs, the paper says the design "
            + ("meets" if design.paper_meets_specs else "fails")
            + " them"
        )
    return "; ".join(parts)


def nascimento_response_table(
    preset: str = "quanser",
    t_end: float = 20.0,
    dt: float = 1e-3,
    t_step: float = 1.0,
    amplitude: float = 1.0,
    with_observer: bool = True,
) -> list[NascimentoRow]:
    """Simulate the paper's closed loops; tabulate overshoot and settling beside its readings.

    Parameters
    ----------
    preset : str
        Plant of :func:`linear_model` (``"quanser"`` reproduces the paper).
    t_end, dt : float
        Record length and sample period, s. 20 s holds the slowest loop's settling.
    t_step : float
        When the reference steps, s (1 s, as the paper's plots).
    amplitude : float
        Step size, m (the metrics are relative: any size gives the same table).
    with_observer : bool
        Also simulate each pole set with the §5.1 observer in the loop (Nascimento (2021) Fig. 9).

    Returns
    -------
    list of NascimentoRow
        One row per design (and per observer loop), in the paper's order. The reference feed
        is Eq. 3.26's K₁ for every loop (§5.3 does not restate it; Fig. 8's scheme is kept).
    """
    A, B, C, _ = linear_model(preset)
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)
    rows: list[NascimentoRow] = []
    for design in NASCIMENTO_DESIGNS:
        K = design_gain(design, A, B)
        N = paper_reference_gain(K)
        loops: list[tuple[bool, control.StateSpace]] = [(False, closed_loop(A, B, C, K, N))]
        if with_observer and design.method == "place":
            loops.append((True, closed_loop(A, B, C, K, N, Ke=Ke)))
        for observed, sys in loops:
            sim = simulate_step(sys, t_end=t_end, dt=dt, t_step=t_step, amplitude=amplitude)
            m2 = step_metrics(sim.t, sim.y, 0.0, amplitude, band=0.02, t0=t_step)
            m5 = step_metrics(sim.t, sim.y, 0.0, amplitude, band=0.05, t0=t_step)
            rows.append(
                NascimentoRow(
                    key=design.key + (" + observer" if observed else ""),
                    source=design.source,
                    observer=observed,
                    overshoot=m2.overshoot,
                    settling_time_2=m2.settling_time,
                    settling_time_5=m5.settling_time,
                    settling_on_axis=t_step + m2.settling_time,
                    meets_specs=(
                        m2.overshoot < NASCIMENTO_SPEC.overshoot
                        and m2.settling_time < NASCIMENTO_SPEC.settling_time
                    ),
                    read_overshoot=design.read_overshoot,
                    read_overshoot_text=design.read_overshoot_text,
                    read_settling_time=design.read_settling_time,
                    read_settling_text=design.read_settling_text,
                    paper_meets_specs=design.paper_meets_specs,
                    settling_reading_minus_axis=(
                        None
                        if design.read_settling_time is None
                        else design.read_settling_time - (t_step + m2.settling_time)
                    ),
                    note=_note(design, m2.overshoot, m2.settling_time),
                )
            )
    return rows


def _signed(x: float | None) -> str:
    return "—" if x is None else f"{x:+.2f} s"


def response_table_markdown(rows: Sequence[NascimentoRow]) -> str:
    """Format :func:`nascimento_response_table` rows as a Markdown table."""
    head = (
        "| design | where | sim Mp | sim ts 2 % | sim ts 5 % | 2 % on plot axis | "
        "paper Mp | paper ts | paper ts − axis | specs sim / paper | note |\n"
        "|---|---|---:|---:|---:|---:|---|---|---:|---|---|\n"
    )
    yes_no = {True: "met", False: "failed"}
    lines = [
        f"| {r.key} | {r.source} | {100 * r.overshoot:.1f} % | {r.settling_time_2:.2f} s | "
        f"{r.settling_time_5:.2f} s | {r.settling_on_axis:.2f} s | {r.read_overshoot_text} | "
        f"{r.read_settling_text} | {_signed(r.settling_reading_minus_axis)} | "
        f"{yes_no[r.meets_specs]} / {yes_no[r.paper_meets_specs]} | "
        f"{r.note} |"
        for r in rows
    ]
    return head + "\n".join(lines) + "\n"


def _fmt_vec(v: np.ndarray, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}f}" for x in np.ravel(v)) + "]"


def _fmt_eig(e: np.ndarray) -> str:
    # Sorted by real part, then imaginary part, for a stable listing (the paper's order varies).
    e = np.sort_complex(np.asarray(e, dtype=complex))
    return ", ".join(
        f"{z.real:.3f}" if abs(z.imag) < 1e-9 else f"{z.real:.3f}{z.imag:+.3f}i" for z in e
    )


def _markdown(header: Sequence[str], rows: Sequence[str]) -> str:
    head = "| " + " | ".join(header) + " |\n|" + "---|" * len(header)
    return "\n".join([head, *rows]) + "\n"


def gains_markdown() -> str:
    """The gains of §5.1 and §5.2 as the paper prints them beside python-control's, Markdown."""
    A, B, C, _ = linear_model("quanser")  # noqa: N806
    rows = [
        f"| {d.key}: K | {d.source} | [{', '.join(d.printed_gain)}] | "
        f"{_fmt_vec(design_gain(d, A, B))} |"
        for d in NASCIMENTO_DESIGNS
        if d.method == "place"
    ]
    Ke = observer_gain(A, C, NASCIMENTO_OBSERVER_POLES)  # noqa: N806
    rows.append(
        "| observer −8, −8, −10, −10: Keᵀ | §5.1 | "
        f"[{', '.join(NASCIMENTO_PRINTED_OBSERVER_GAIN)}] | {_fmt_vec(Ke)} |"
    )
    return _markdown(("design", "where", "paper prints", "python-control"), rows)


def lqr_markdown() -> str:
    """The LQR eigenvalues of Tables 2–4 as printed beside python-control's, Markdown."""
    A, B, _, _ = linear_model("quanser")  # noqa: N806
    rows = []
    for d in NASCIMENTO_DESIGNS:
        if d.method != "lqr":
            continue
        K, eig = lqr_gain(A, B, np.diag(d.q_diag), d.r)  # noqa: N806
        q = "diag(" + ", ".join(f"{x:g}" for x in d.q_diag) + ")"
        printed = ", ".join(s.replace("j", "i") for s in d.printed_eigenvalues)
        rows.append(
            f"| {q} | {d.r:g} | {d.source} | {printed} | {_fmt_eig(eig)} | {_fmt_vec(K, 3)} |"
        )
    header = ("Q", "R", "where", "paper prints", "python-control eig(A − BK)", "python-control K")
    return _markdown(header, rows)
