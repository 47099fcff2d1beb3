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


def plot_figure(result: ScenarioResult, cfg: ScenarioConfig) -> Any:
    """The figure ``--plot`` saves (matplotlib, Agg): readable alone — a title with the
    scenario, preset and seed; one panel per unit with its label; every instant the scenario
    acted at, the band it is judged by and the time its figure names, each labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    signals = result.plot_signals or ("roll_deg", "pitch_deg")
    units: dict[str, list[str]] = {}
    for name in signals:
        units.setdefault(unit_of(name)[1], []).append(name)
    fig, axes = plt.subplots(len(units), 1, sharex=True, squeeze=False,
                             figsize=(9, 2.6 + 2.2 * len(units)), dpi=110)  # fmt: skip
    axis_of: dict[str, Any] = {}
    for ax, (unit, names) in zip(axes[:, 0], units.items(), strict=True):
        for name in names:
            ax.plot(tr.t_s, getattr(tr, name), label=signal_label(name), linewidth=1.2)
            axis_of[name] = ax
        what = unit_of(names[0])[0] if len(names) > 1 else signal_label(names[0])
        ax.set_ylabel(f"{what} ({unit})" if unit else what)
        ax.grid(True, alpha=0.3)
    marks = result.marks
    for band in marks.bands:
        ax = axis_of.get(band.signal, axes[0, 0])
        ax.fill_between([band.t0_s, band.t1_s], band.lo, band.hi, color="tab:green",
                        alpha=0.18, label=band.label)  # fmt: skip
    for ax in axes[:, 0]:
        for t, label in marks.events:
            ax.axvline(t, color="tab:red", linestyle="--", linewidth=1.0,
                       label=label if ax is axes[0, 0] else None)  # fmt: skip
        for t, label in marks.results:
            ax.axvline(t, color="tab:purple", linestyle=":", linewidth=1.2,
                       label=label if ax is axes[0, 0] else None)  # fmt: skip
        ax.legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("sim time (s)")
    fig.suptitle(plot_title(result, cfg))
    fig.tight_layout()
    return fig


def save_plot(result: ScenarioResult, path: str, cfg: ScenarioConfig | None = None) -> None:
    """Plot the scenario's signals of interest against time into ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = plot_figure(result, cfg if cfg is not None else ScenarioConfig())
    fig.savefig(path)
    plt.close(fig)
