"""Figures of the IR sensor model for ``docs/sensors.md``.

Two PNGs:

- ``sensor_transfer.png``: each sensor's output (codes of 19.53 mV) against distance, the
  continuous curve and its 8-bit steps, over the calibration table's points (firmware
  ``rangeLevel`` / ``voltLevel``), with the fold-back below 65 mm and the datasheet's
  inverse-distance law beyond 320 mm; beside it, the firmware's mapping code → distance.
- ``sensor_fig12_trace.png``: 640 raw samples of the right sensor 104 µs apart with the ball in
  slight motion, like Côrte Real (2021) Fig. 12: two updates, the quiet stretch after each, the 32
  LED spikes one per 9 samples, and what a 36-sample mode and mean make of it.

Usage::

    python scripts/sensor_figures.py [--out docs/img] [--seed 4]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from ballbeam_env.sensors import (  # noqa: E402
    MAX_RANGE_MM,
    MIN_RANGE_MM,
    RANGE_LEVEL_MM,
    RIGHT,
    VOLT_LEVEL_CODE,
    SensorPair,
    SensorParams,
    mode_filter,
    ranges_from_codes,
    transfer_code,
)

SENSOR_NAMES = ("left", "right")
COLOURS = ("tab:blue", "tab:orange")


def transfer_figure(path: Path) -> None:
    """Transfer curves against the table's points, and the firmware's inverse mapping."""
    params = SensorParams()
    distance_mm = np.linspace(0.0, 600.0, 3001)
    fig, (ax_curve, ax_map) = plt.subplots(1, 2, figsize=(11, 4.2), width_ratios=(3, 2))
    for sensor in (0, 1):
        continuous = transfer_code(distance_mm, sensor, params)
        stepped = np.clip(np.floor(continuous + 0.5), 0, 255)
        ax_curve.plot(
            distance_mm,
            continuous,
            color=COLOURS[sensor],
            lw=1.0,
            label=f"{SENSOR_NAMES[sensor]}: model",
        )
        ax_curve.step(distance_mm, stepped, where="mid", color=COLOURS[sensor], lw=0.5, alpha=0.6)
        ax_curve.plot(
            RANGE_LEVEL_MM,
            VOLT_LEVEL_CODE[sensor],
            "o",
            color=COLOURS[sensor],
            ms=4,
            mfc="none",
            label=f"{SENSOR_NAMES[sensor]}: firmware table",
        )
        codes = np.arange(256)
        ax_map.plot(
            codes,
            ranges_from_codes(codes, sensor),
            color=COLOURS[sensor],
            lw=1.0,
            label=f"{SENSOR_NAMES[sensor]}: range_from_code",
        )
        ax_map.plot(
            VOLT_LEVEL_CODE[sensor], RANGE_LEVEL_MM, "o", color=COLOURS[sensor], ms=4, mfc="none"
        )
    for edge in (MIN_RANGE_MM, MAX_RANGE_MM):
        ax_curve.axvline(edge, color="0.6", lw=0.8, ls="--")
    ax_curve.axvspan(0, MIN_RANGE_MM, color="0.9", zorder=0)
    ax_curve.text(4, 8, "fold-back\n(ambiguous)", fontsize=8)
    ax_curve.text(330, 100, "datasheet law\nb + a/d beyond 320 mm", fontsize=8)
    ax_curve.axvline(580, color="0.3", lw=0.8, ls=":")
    ax_curve.text(583, 60, "far end stop\n(580 mm)", fontsize=7, rotation=90)
    labels = (
        ("distance face → ball surface (mm)", "output (codes of 19.53 mV)", (0, 600), (0, 175)),
        ("mode code (ADCH)", "firmware range (mm)", (0, 180), (50, 340)),
    )
    titles = ("GP2Y0A21YK0F transfer, the bench's two units", "firmware mapping (lines 203–211)")
    axes = (ax_curve, ax_map)
    for ax, (xlabel, ylabel, xlim, ylim), title in zip(axes, labels, titles, strict=True):
        ax.set(xlabel=xlabel, ylabel=ylabel, title=title, xlim=xlim, ylim=ylim)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trace_figure(path: Path, seed: int) -> None:
    """640 raw right-sensor samples, 104 µs apart, ball creeping toward the sensor."""
    params = SensorParams()
    pair = SensorPair(params, seed=seed)
    spacing = params.sample_spacing_s
    n_samples, chunk = 640, 16
    # Start the trace 135 samples before a right-sensor update, like Fig. 12.
    period, phase = pair.periods_s[RIGHT], pair.phases_s[RIGHT]
    first_update = phase + np.ceil((0.2 - phase) / period) * period
    t0 = first_update - 135 * spacing
    speed = 0.15  # m/s toward the right sensor: "em leve movimento", ~2 codes per update

    def x_at(t: float) -> float:
        return 0.12 + speed * t

    for t in np.arange(0.0, t0, 0.02):  # the ball's motion before the trace (history only)
        pair.raw_samples(float(t), x_at(float(t)), RIGHT, 0)
    samples = np.concatenate(
        [
            pair.raw_samples(t0 + k * spacing, x_at(t0 + k * spacing), RIGHT, chunk)
            for k in range(0, n_samples, chunk)
        ]
    ).astype(int)
    index = np.arange(n_samples)
    fig, ax = plt.subplots(figsize=(11, 3.8))
    ax.plot(index, samples, color="tab:orange", lw=0.8, label="raw ADCH, right sensor")
    updates = [(u - t0) / spacing for u in first_update + np.arange(2) * period]
    for u in updates:
        ax.axvline(u, color="0.4", ls="--", lw=0.8)
        ax.text(u + 3, samples.min() - 1.5, f"update ≈ {u:.0f}", fontsize=8)
    modes, means, centres = [], [], []
    for start in range(0, n_samples - 35, 36):
        window = samples[start : start + 36]
        modes.append(mode_filter(window))
        means.append(window.mean())
        centres.append(start + 17.5)
    ax.plot(centres, modes, "s", color="k", ms=4, label="mode of 36 samples")
    ax.plot(centres, means, "^", color="tab:red", ms=4, mfc="none", label="mean of 36 samples")
    ax.set(
        xlabel="sample (104 µs apart)",
        ylabel="code",
        xlim=(0, n_samples),
        title="Raw samples like Côrte Real (2021) Fig. 12: quiet after an update, 32 LED spikes",
    )
    ax.set_ylim(samples.min() - 3, samples.max() + 3)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/img"), help="output directory")
    parser.add_argument("--seed", type=int, default=4, help="seed of the trace's sensor pair")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    transfer_figure(args.out / "sensor_transfer.png")
    trace_figure(args.out / "sensor_fig12_trace.png", args.seed)
    print(f"wrote {args.out / 'sensor_transfer.png'} and {args.out / 'sensor_fig12_trace.png'}")


if __name__ == "__main__":
    main()
