"""The encoder sweep of `studio sensing --sweep` as a PNG (matplotlib, off-screen).

One column per encoder field (resolution, noise, rate), its values as categories: on top the
estimator's outcome agreement and its contact precision and recall at the end of closing [%],
below the median detection delay [ms] and the mean absolute width error [mm]. The design's value
of each field is marked.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402  (after choosing the off-screen backend)

FIELD_TITLES = {"sensor_resolution_bits": "resolution [bits]", "sensor_noise_deg": "noise [deg]",
                "sensor_rate_hz": "rate [Hz]"}


def _pct(v: float | None) -> float:
    return float("nan") if v is None else 100.0 * float(v)


def _val(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def _headroom(ax: Any, values: list[float]) -> None:
    """From 0 to a fifth above the largest finite value (a flat line does not sit on the frame)."""
    finite = [v for v in values if v == v]
    ax.set_ylim(0, 1.2 * max(finite) if finite and max(finite) > 0 else 1.0)


def sweep_png(rows: Sequence[Mapping[str, Any]], design_values: Mapping[str, float], title: str = "") -> bytes:
    """The sweep rows (`studio.detection.sweep_sensors`) as a 2 x N PNG; `design_values` marks the defaults."""
    fields = list(dict.fromkeys(str(r["field"]) for r in rows))
    fig = Figure(figsize=(4.2 * max(len(fields), 1), 6.6), dpi=100)
    axes = fig.subplots(2, max(len(fields), 1), squeeze=False)
    for c, name in enumerate(fields):
        sel = [r for r in rows if r["field"] == name]
        x = list(range(len(sel)))
        labels = [f"{float(r['value']):g}" for r in sel]
        top, bottom = axes[0][c], axes[1][c]
        top.plot(x, [_pct(r["agreement_ratio"]) for r in sel], "o-", color="tab:blue", lw=2, label="outcome agreement")
        top.plot(x, [_pct(r["contact_precision"]) for r in sel], "s--", color="tab:green", label="contact precision")
        top.plot(x, [_pct(r["contact_recall"]) for r in sel], "^:", color="tab:red", label="contact recall")
        top.set_ylim(-3, 103)
        top.set_ylabel("%")
        top.set_title(FIELD_TITLES.get(name, name), fontsize=10)
        bottom.plot(x, [_val(r["delay_median_ms"]) for r in sel], "o-", color="tab:purple", label="median delay [ms]")
        bottom.set_ylabel("delay [ms]", color="tab:purple")
        twin = bottom.twinx()
        twin.plot(x, [_val(r["width_error_mean_abs_mm"]) for r in sel], "s--", color="tab:orange",
                  label="width error mean |e| [mm]")
        twin.set_ylabel("width error [mm]", color="tab:orange")
        _headroom(twin, [_val(r["width_error_mean_abs_mm"]) for r in sel])
        _headroom(bottom, [_val(r["delay_median_ms"]) for r in sel])
        for ax in (top, bottom):
            ax.set_xticks(x, labels)
            ax.grid(alpha=0.3)
            default = design_values.get(name)
            for k, r in enumerate(sel):
                if default is not None and float(r["value"]) == float(default):
                    ax.axvline(k, color="grey", ls="--", lw=1)
        bottom.set_xlabel(FIELD_TITLES.get(name, name) + " (dashed: the design's)")
        if c == 0:
            top.legend(loc="lower right", fontsize=8)
            lines = bottom.get_legend_handles_labels()
            lines2 = twin.get_legend_handles_labels()
            bottom.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
