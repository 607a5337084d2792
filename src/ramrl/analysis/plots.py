"""Figures of learning curves from ``episodes.parquet`` (matplotlib, Agg backend).

Every function takes the episode table (the schema of :mod:`ramrl.experiments.runner`) and
writes PNG and SVG files; curves are labelled with the number of experiments they hold, so
a half-finished sweep plots honestly.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

__all__ = ["cumulative_table", "plot_learning_curves"]

_COLORS = {"ram-rmax": "#1f77b4", "rmax": "#d62728", "q-learning": "#2ca02c",
           "met-ram-rmax": "#9467bd"}
_LABELS = {"ram-rmax": "RAM-Rmax", "rmax": "Rmax", "q-learning": "Q-learning",
           "met-ram-rmax": "MetRAMRmax (types learned)"}


def _label(agent: str, n: int) -> str:
    return f"{_LABELS.get(agent, agent)} ({n} experiment{'s' if n != 1 else ''})"


def cumulative_table(episodes: pd.DataFrame, column: str = "return") -> dict[str, np.ndarray]:
    """Per agent, an (experiments, runs) array of the cumulative sum of ``column``.

    Experiments with fewer runs than the longest are dropped from that agent's array.
    """
    out = {}
    for agent, df in episodes.groupby("agent", sort=False):
        wide = df.pivot(index="experiment", columns="episode", values=column)
        wide = wide.dropna(axis=0, how="any")
        out[str(agent)] = np.cumsum(wide.to_numpy(dtype=float), axis=1)
    return out


def _save(fig, out: Path, stem: str) -> list[Path]:
    paths = []
    for ext in ("png", "svg"):
        path = out / f"{stem}.{ext}"
        fig.savefig(path, dpi=130, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def plot_learning_curves(episodes: pd.DataFrame, out_dir: str | Path, *,
                         v_star: float | None = None, max_runs: int | None = 500,
                         stem: str = "figure4", title: str = "") -> list[Path]:
    """The paper's Figure 4 and two companions.

    * ``{stem}``: cumulative reward vs run, one curve per learner (mean over experiments),
      error bars at min and max over experiments (as in the paper), up to ``max_runs``;
      a second panel shows the per-run reward (mean over experiments, smoothed over 10
      runs) with the optimal policy's expected return ``v_star`` as a line.
    * ``{stem}-policy-value``: the exact value of each learner's greedy policy after each
      run, divided by V*(start), mean with a min-max band: learning without episode noise.

    Returns:
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for agent, cum in cumulative_table(episodes).items():
        if cum.size == 0:
            continue
        runs = cum.shape[1] if max_runs is None else min(cum.shape[1], max_runs)
        x = np.arange(1, runs + 1)
        mean, lo, hi = cum[:, :runs].mean(0), cum[:, :runs].min(0), cum[:, :runs].max(0)
        color = _COLORS.get(agent)
        ax.plot(x, mean, color=color, label=_label(agent, cum.shape[0]))
        step = max(1, runs // 25)
        idx = np.arange(step - 1, runs, step)
        ax.errorbar(x[idx], mean[idx], yerr=[mean[idx] - lo[idx], hi[idx] - mean[idx]],
                    fmt="none", ecolor=color, capsize=2, lw=0.8)
        per_run = np.diff(np.concatenate([np.zeros((cum.shape[0], 1)), cum], axis=1), axis=1)
        smooth = pd.Series(per_run[:, :runs].mean(0)).rolling(10, min_periods=1).mean()
        ax2.plot(x, smooth, color=color, label=_LABELS.get(agent, agent))
    if v_star is not None:
        ax2.axhline(v_star, color="k", ls="--", lw=1, label=f"optimal policy ({v_star:.3f})")
    ax.set(xlabel="run", ylabel="cumulative reward",
           title=title or "Cumulative reward (mean; bars: min and max over experiments)")
    ax2.set(xlabel="run", ylabel="reward per run (mean, 10-run average)",
            title="Reward per run")
    ax.legend(loc="lower left", fontsize=8)
    ax2.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    ax2.grid(alpha=0.3)
    written += _save(fig, out, stem)
    if v_star is not None and "policy_value" in episodes:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for agent, df in episodes.groupby("agent", sort=False):
            wide = df.pivot(index="experiment", columns="episode", values="policy_value")
            ratio = wide.to_numpy(dtype=float) / v_star
            # NaN (a policy that may never terminate) and -inf plot at the bottom.
            ratio = np.where(np.isfinite(ratio), ratio, -1.0).clip(-1.0, 1.05)
            x = np.arange(1, ratio.shape[1] + 1)
            color = _COLORS.get(str(agent))
            ax.plot(x, ratio.mean(0), color=color, label=_label(str(agent), ratio.shape[0]))
            ax.fill_between(x, ratio.min(0), ratio.max(0), color=color, alpha=0.15)
        ax.axhline(1.0, color="k", ls="--", lw=1)
        ax.axhline(0.9, color="k", ls=":", lw=1, label="90% of V* (elbow threshold)")
        ax.set(xlabel="run", ylabel="policy value / V*(start)", xscale="log",
               title="Exact value of the greedy policy after each run (band: min-max)")
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
        written += _save(fig, out, f"{stem}-policy-value")
    return written
