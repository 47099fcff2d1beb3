"""Presenting a scenario's result: a text table, and a PNG plot (matplotlib, optional)."""

from __future__ import annotations

import math
from typing import Any

from sim.scenarios.catalog import ScenarioResult
from sim.scenarios.runner import ScenarioConfig


def format_table(result: ScenarioResult, cfg: ScenarioConfig) -> str:
    head = f"scenario {result.name}  preset {cfg.preset}  seed {cfg.seed}"
    if cfg.params:
        head += "  " + " ".join(f"{k}={v:g}" for k, v in cfg.params.items())
    width = max(len(k) for k in result.figures) if result.figures else 10
    lines = [head, "-" * len(head)]
    for name, value in result.figures.items():
        text = "n/a (never reached)" if not math.isfinite(value) else f"{value:.4g}"
        lines.append(f"{name:<{width}}  {text}")
    lines.extend(result.notes)
    return "\n".join(lines)


# Signal-name suffix → (what, unit) for the axis labels; signals of one unit share an axis.
UNITS = (("_dps", "rate", "°/s"), ("_deg", "angle", "°"), ("_m", "position", "m"),
         ("_v", "voltage", "V"), ("_mps", "speed", "m/s"))  # fmt: skip
NICE = {"alt_m": "altitude", "north_m": "north", "east_m": "east", "p_dps": "roll rate",
        "q_dps": "pitch rate", "r_dps": "yaw rate", "battery_v": "battery voltage",
        "roll_rate_target_dps": "roll rate target"}  # fmt: skip
PLOT_INSTALL = "pip install 'quadpilot[plot]'"


def plot_available() -> str | None:
    """None when ``--plot`` can draw, else why not and how to fix it (checked before flying)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return f"--plot needs matplotlib, which is not installed: {PLOT_INSTALL} (or pip " \
            "install matplotlib); nothing was flown"  # fmt: skip
    return None


def unit_of(signal: str) -> tuple[str, str]:
    """(what, unit) of a trace signal by its name's unit suffix."""
    for suffix, what, unit in UNITS:
        if signal.endswith(suffix):
            return what, unit
    return signal, ""


def signal_label(signal: str) -> str:
    """A legend label: ``roll_target_deg`` → "roll target"."""
    if signal in NICE:
        return NICE[signal]
    for suffix, _, _ in UNITS:
        if signal.endswith(suffix):
            return signal.removesuffix(suffix).replace("_", " ")
    return signal


def plot_title(result: ScenarioResult, cfg: ScenarioConfig) -> str:
    title = f"quadpilot scenario {result.name} · preset {cfg.preset} · seed {cfg.seed}"
    if cfg.params:
        title += " · " + " ".join(f"{k}={v:g}" for k, v in cfg.params.items())
    return title


ZOOMS_MAX = 3  # zoomed panels, one per judged band (a step, the push)
ZOOM_BEFORE_S = 0.3
ZOOM_AFTER_S = 0.8  # after the figure's instant (settled, recovered), or 1.5 s after the event


def _legend(ax: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, Any] = {}
    for h, label in zip(handles, labels, strict=True):
        seen.setdefault(label, h)
    if seen:
        ax.legend(list(seen.values()), list(seen), loc="best", fontsize="small")


def _draw(ax: Any, tr: Any, names: list[str], marks: Any, legend: bool) -> None:
    for name in names:
        ax.plot(tr.t_s, getattr(tr, name), label=signal_label(name), linewidth=1.2)
    for band in marks.bands:
        if band.signal in names:
            ax.fill_between([band.t0_s, band.t1_s], band.lo, band.hi, color="tab:green",
                            alpha=0.25, label=band.label)  # fmt: skip
    for t, label in marks.events:
        ax.axvline(t, color="tab:red", linestyle="--", linewidth=1.0, label=label)
    for t, label in marks.results:
        ax.axvline(t, color="tab:purple", linestyle=":", linewidth=1.4, label=label)
    what = unit_of(names[0])
    ax.set_ylabel(f"{what[0] if len(names) > 1 else signal_label(names[0])} ({what[1]})"
                  if what[1] else names[0])  # fmt: skip
    ax.grid(True, alpha=0.3)
    if legend:
        _legend(ax)


def plot_figure(result: ScenarioResult, cfg: ScenarioConfig) -> Any:
    """The figure ``--plot`` saves (matplotlib, Agg), readable alone: a title with the scenario,
    preset and seed; a panel per unit with its label; every instant the scenario acted at (a
    step, the push), the band it is judged by (2 %, ±0.5°) and the time its figure names
    (settled, recovered), each labelled — and a zoomed panel on each judged band, where the
    band and the settling can be seen."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    marks = result.marks
    signals = result.plot_signals or ("roll_deg", "pitch_deg")
    units: dict[str, list[str]] = {}
    for name in signals:
        units.setdefault(unit_of(name)[1], []).append(name)
    zooms = marks.bands[:ZOOMS_MAX]
    rows = len(units) + (1 if zooms else 0)
    fig = plt.figure(figsize=(9, 1.6 + 2.6 * rows), dpi=110)
    grid = fig.add_gridspec(rows, max(1, len(zooms)))
    top = None
    for i, names in enumerate(units.values()):
        ax = fig.add_subplot(grid[i, :], sharex=top)
        top = top or ax
        _draw(ax, tr, names, marks, legend=True)
    top_axes = fig.axes
    top_axes[-1].set_xlabel("sim time (s)")
    for j, band in enumerate(zooms):
        ax = fig.add_subplot(grid[rows - 1, j])
        names = next(n for n in units.values() if band.signal in n)
        _draw(ax, tr, names, marks, legend=False)
        event = max((e for e in marks.events if e[0] <= band.t0_s + 1e-9), default=None)
        t_event = event[0] if event else band.t0_s
        found = min((r for r in marks.results if r[0] >= t_event), default=None)
        t_result = found[0] if found else t_event + 0.7
        what = [x[1] for x in (event, found) if x is not None]
        t1 = min(band.t1_s, max(t_result + ZOOM_AFTER_S, t_event + 1.5))
        ax.set_xlim(t_event - ZOOM_BEFORE_S, t1)
        i0, i1 = tr.window(t_event - ZOOM_BEFORE_S, t1)
        ys = [y for n in names for y in getattr(tr, n)[i0:i1]] + [band.lo, band.hi]
        pad = 0.08 * (max(ys) - min(ys) or 1.0)
        ax.set_ylim(min(ys) - pad, max(ys) + pad)
        ax.set_xlabel("sim time (s)")
        ax.set_title(" · ".join([*what[:1], band.label, *what[1:]]), fontsize="small")
    fig.suptitle(plot_title(result, cfg))
    fig.tight_layout()
    return fig


def save_plot(result: ScenarioResult, path: str, cfg: ScenarioConfig | None = None) -> None:
    """Plot the scenario's signals of interest against time into ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = plot_figure(result, cfg if cfg is not None else ScenarioConfig())
    fig.savefig(path)
    plt.close(fig)
