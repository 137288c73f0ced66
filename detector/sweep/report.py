"""What a sweep found: the summary (stdout and ``summary.json``) and the figures (``figures/*.png``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from detector.io._atomic import replaced

__all__ = ["summarize_sweep", "sweep_table", "write_sweep_figures", "SETTINGS"]

SETTINGS = ("k", "gamma", "thresholds", "model_error")
"""The detector settings a sweep may cross with the push grid."""


def _save(fig, path: Path) -> Path:
    """Write ``fig`` as PNG whole or not at all (a kill while writing leaves no truncated image)."""
    fig.tight_layout()
    with replaced(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def _rows(table) -> list[dict]:
    """The rows that are results: neither a failed point (broken physics, bad input ...) nor a detector that
    diverged in its episode (what it reported after diverging is no detection and no false alarm)."""
    return [r for r in table.to_pylist() if r["error"] is None and r["diverged_at_s"] is None]


def _direction_key(r: dict, several_points: bool) -> str:
    """The key of "smallest push caught everywhere": the direction, and the contact point when several are
    swept (``push1 at link2``)."""
    point = r.get("point") or "ee"
    return f"{r['direction_name']} at {point}" if several_points else r["direction_name"]


def summarize_sweep(table, facts: dict[str, Any]) -> dict[str, Any]:
    """Per detector: detection rate, median delay, smallest magnitude caught at every onset and duration
    (per direction, and per contact point when several are swept), isolation rate (the detected pushes
    isolated to the push's link), false alarms per episode; per crossed setting and per contact point the
    same by value; and run facts.

    Failed points (their episode raised: broken physics, an input refused) and episodes in which the
    detector diverged count apart (``failed_episodes``, ``diverged_episodes``), never as missed pushes or
    false alarms; ``episodes`` counts the rest, on which the rates are computed."""
    all_rows = table.to_pylist()
    rows = _rows(table)
    failures = [{"index": r["index"], "error": r["error"]} for r in all_rows if r["error"] is not None]
    n_failed = len({f["index"] for f in failures})
    detectors: dict[str, Any] = {}
    points = sorted({r.get("point") or "ee" for r in rows})
    several = len(points) > 1
    for name in sorted({r["detector"] for r in all_rows if r["detector"] is not None}):
        mine = [r for r in rows if r["detector"] == name]
        diverged = sum(r["detector"] == name and r["diverged_at_s"] is not None for r in all_rows if r["error"] is None)
        pushed = [r for r in mine if r["magnitude_n"] > 0]
        caught = [r for r in pushed if r["detected"] and not r["alarm_at_onset"]]
        minimal = {}
        for direction in sorted({_direction_key(r, several) for r in pushed}):
            by_mag: dict[float, list[bool]] = {}
            for r in pushed:
                if _direction_key(r, several) == direction:
                    by_mag.setdefault(r["magnitude_n"], []).append(bool(r["detected"] and not r["alarm_at_onset"]))
            # The smallest magnitude from which on every larger one is caught at every point, too.
            mags = sorted(by_mag)
            from_here = [m for i, m in enumerate(mags) if all(all(by_mag[x]) for x in mags[i:])]
            minimal[direction] = from_here[0] if from_here else None
        by_setting = {}
        for setting in SETTINGS:
            values = sorted({r[setting] for r in mine if r[setting] is not None})
            if len(values) > 1:
                by_setting[setting] = [
                    {
                        "value": v,
                        "detection_rate": _rate([r for r in pushed if r[setting] == v]),
                        "false_alarms_per_episode": float(
                            np.mean([r["false_alarms"] for r in mine if r[setting] == v])
                        ),
                    }
                    for v in values
                ]
        by_point = {}
        if several:
            for point in points:
                here = [r for r in pushed if (r.get("point") or "ee") == point]
                by_point[point] = {
                    "detection_rate": _rate(here),
                    "isolation_rate": _isolation_rate(here),
                    "median_force_estimate_error_n": _median([r.get("force_estimate_error_n") for r in here]),
                }
        delays = [r["delay_ms"] for r in caught]
        detectors[name] = {
            "episodes": len(mine),
            "detection_rate": _rate(pushed),
            "median_delay_ms": float(np.median(delays)) if delays else None,
            "minimal_magnitude_caught_everywhere_n": minimal,
            "false_alarms_per_episode": float(np.mean([r["false_alarms"] for r in mine])) if mine else None,
            "isolation_rate": _isolation_rate(pushed),
            "median_force_estimate_error_n": _median([r.get("force_estimate_error_n") for r in pushed]),
            "diverged_episodes": diverged,
            "failed_episodes": n_failed,
            "by_setting": by_setting,
            "by_point": by_point,
        }
    return {"facts": facts, "failures": failures, "detectors": detectors}


def _isolation_rate(rows: list[dict]) -> float | None:
    """Of the pushes detected (not already in alarm), the fraction isolated to the push's own link."""
    caught = [r for r in rows if r["detected"] and not r["alarm_at_onset"] and r.get("isolation_correct") is not None]
    return float(np.mean([bool(r["isolation_correct"]) for r in caught])) if caught else None


def _median(values: list) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else None


def _rate(rows: list[dict]) -> float | None:
    if not rows:
        return None
    return float(np.mean([bool(r["detected"] and not r["alarm_at_onset"]) for r in rows]))


def sweep_table(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table (what ``sweep`` prints)."""
    directions = sorted(
        {d for det in summary["detectors"].values() for d in det["minimal_magnitude_caught_everywhere_n"]}
    )
    columns = ["detector", "episodes", "detection rate", "median delay [ms]", "false alarms / episode"]
    columns += ["diverged", "failed"]
    columns += [f"smallest push caught everywhere, {d} [N]" for d in directions]
    several = any(det.get("by_point") for det in summary["detectors"].values())
    if several:  # a sweep over contact points: isolation is a result too (the paper's sweeps have one point)
        columns.append("isolated to the push's link")
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for name, det in summary["detectors"].items():
        rate = "-" if det["detection_rate"] is None else f"{det['detection_rate']:.0%}"
        delay = "-" if det["median_delay_ms"] is None else f"{det['median_delay_ms']:.0f}"
        minimal = [det["minimal_magnitude_caught_everywhere_n"].get(d) for d in directions]
        cells = ["none" if m is None else f"{m:g}" for m in minimal]
        fa = det["false_alarms_per_episode"]
        counts = [str(det["episodes"]), rate, delay, "-" if fa is None else f"{fa:.2f}"]
        row = [name, *counts, str(det.get("diverged_episodes", 0)), str(det.get("failed_episodes", 0)), *cells]
        if several:
            iso = det.get("isolation_rate")
            row.append("-" if iso is None else f"{iso:.0%}")
        lines.append("| " + " | ".join(row) + " |")
    facts = summary["facts"]
    rate = facts.get("episodes_per_min")
    lines.append(
        f"\n{facts['points']} points ({facts['run']} run, {facts['skipped']} resumed, {facts['failed']} failed), "
        f"{facts['wall_time_s']:.1f} s on {facts['workers']} worker(s)"
        + (f", {rate:.0f} episodes per minute" if rate else "")
    )
    return "\n".join(lines)


def _grid(rows: list[dict], value) -> tuple[np.ndarray, list[float], list[float]]:
    mags = sorted({r["magnitude_n"] for r in rows})
    onsets = sorted({r["onset_s"] for r in rows})
    grid = np.full((len(mags), len(onsets)), np.nan)
    for i, m in enumerate(mags):
        for j, o in enumerate(onsets):
            cell = [r for r in rows if r["magnitude_n"] == m and r["onset_s"] == o]
            values = [v for v in (value(r) for r in cell) if v is not None]
            if values:
                grid[i, j] = float(np.median(values)) if value is _delay else float(np.mean(values))
    return grid, mags, onsets


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:  # a sweep whose every point failed has nothing to label
        ax.legend()


def _delay(r: dict) -> float | None:
    return r["delay_ms"] if r["detected"] and not r["alarm_at_onset"] else None


def _heatmap(
    path: Path,
    grid: np.ndarray,
    mags: list[float],
    onsets: list[float],
    title: str,
    label: str,
    vmin: float | None,
    vmax: float | None,
) -> Path:
    fig, ax = plt.subplots(figsize=(8, 5))
    image = ax.imshow(grid, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
    ax.set_xticks(range(len(onsets)), [f"{o:g}" for o in onsets], rotation=45)
    ax.set_yticks(range(len(mags)), [f"{m:g}" for m in mags])
    ax.set_xlabel("push onset [s]")
    ax.set_ylabel("push magnitude [N]")
    ax.set_title(title)
    fig.colorbar(image, ax=ax, label=label)
    return _save(fig, path)


def write_sweep_figures(table, summary: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Per detector: detection rate and median delay over magnitude x onset; the smallest push caught
    everywhere per direction; false alarms against each crossed setting (or against detection rate)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = _rows(table)
    written = []
    for name in summary["detectors"]:
        mine = [r for r in rows if r["detector"] == name and r["magnitude_n"] > 0]
        if not mine:
            continue
        grid, mags, onsets = _grid(mine, lambda r: float(bool(r["detected"] and not r["alarm_at_onset"])))
        written.append(
            _heatmap(
                out_dir / f"detection_rate_{name}.png",
                grid,
                mags,
                onsets,
                f"{name}: detection rate (over directions, durations, settings)",
                "rate",
                0,
                1,
            )
        )
        grid, mags, onsets = _grid(mine, _delay)
        written.append(
            _heatmap(
                out_dir / f"median_delay_{name}.png",
                grid,
                mags,
                onsets,
                f"{name}: median detection delay (detected points)",
                "delay [ms]",
                None,
                None,
            )
        )
    written.append(_minimal_figure(rows, summary, out_dir / "minimal_magnitude.png"))
    written.append(_tradeoff_figure(summary, out_dir / "tradeoff.png"))
    return written


def _minimal_figure(rows: list[dict], summary: dict[str, Any], path: Path) -> Path:
    """The smallest push caught everywhere, per direction and detector (hatched: not caught everywhere)."""
    names = list(summary["detectors"])
    directions = sorted(
        {d for det in summary["detectors"].values() for d in det["minimal_magnitude_caught_everywhere_n"]}
    )
    fig, ax = plt.subplots(figsize=(8, 4.5))
    width = 0.8 / max(1, len(names))
    top = max([r["magnitude_n"] for r in rows] or [1.0])
    for i, name in enumerate(names):
        values = [summary["detectors"][name]["minimal_magnitude_caught_everywhere_n"].get(d) for d in directions]
        heights = [top * 1.05 if v is None else v for v in values]
        bars = ax.bar(np.arange(len(directions)) + i * width, heights, width, label=name)
        for bar, v in zip(bars, values, strict=True):
            if v is None:
                bar.set_hatch("//")
                bar.set_alpha(0.4)
    ax.set_xticks(np.arange(len(directions)) + width * (len(names) - 1) / 2, directions)
    ax.set_ylabel("smallest push caught at every onset and duration [N]")
    ax.set_title("Smallest push caught everywhere, per direction\n(hatched: not caught everywhere up to the largest)")
    _legend(ax)
    return _save(fig, path)


def _tradeoff_figure(summary: dict[str, Any], path: Path) -> Path:
    """The trade-off: detection rate against false alarms per episode, over each crossed setting (or one
    point per detector when none is crossed)."""
    crossed = sorted({s for det in summary["detectors"].values() for s in det["by_setting"]})
    fig, axes = plt.subplots(1, max(1, len(crossed)), figsize=(6 * max(1, len(crossed)), 4.5), squeeze=False)
    if crossed:
        for ax, setting in zip(axes[0], crossed, strict=True):
            for name, det in summary["detectors"].items():
                points = det["by_setting"].get(setting)
                if points:
                    fa = [p["false_alarms_per_episode"] for p in points]
                    ax.plot(fa, [p["detection_rate"] for p in points], "o-", label=name)
                    for p in points:
                        ax.annotate(f"{p['value']:g}", (p["false_alarms_per_episode"], p["detection_rate"]), fontsize=7)
            ax.set_xlabel("false alarms per episode")
            ax.set_ylabel("detection rate")
            ax.set_title(f"trade-off over {setting} (values annotated)")
            _legend(ax)
            ax.grid(alpha=0.3)
    else:
        ax = axes[0, 0]
        for name, det in summary["detectors"].items():
            if det["false_alarms_per_episode"] is not None:  # None: every episode of it diverged or failed
                ax.plot(det["false_alarms_per_episode"], det["detection_rate"] or 0.0, "o", label=name)
        ax.set_xlabel("false alarms per episode")
        ax.set_ylabel("detection rate")
        ax.set_title("detection against false alarms (no detector setting crossed)")
        _legend(ax)
        ax.grid(alpha=0.3)
    return _save(fig, path)
