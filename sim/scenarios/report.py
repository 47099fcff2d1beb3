"""Presenting a scenario's result: a text table, and a PNG plot (matplotlib, optional)."""

from __future__ import annotations

import math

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


def save_plot(result: ScenarioResult, path: str) -> None:
    """Plot the scenario's signals of interest against time into ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    signals = result.plot_signals or ("roll_deg", "pitch_deg")
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    for name in signals:
        ax.plot(tr.t_s, getattr(tr, name), label=name, linewidth=1.2)
    ax.set_xlabel("time (s)")
    ax.set_title(f"quadpilot scenario {result.name}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
