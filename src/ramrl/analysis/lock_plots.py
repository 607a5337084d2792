"""Plots of the combination-lock reproduction (matplotlib, Agg backend).

* :func:`plot_scaling`: steps to the goal vs n on log-log axes, one curve per learner
  (mean over seeds, with the min-max range shaded), the fitted exponent of n in the legend,
  and the reference curves m n^2 (the paper's Omega(m n^2)) and n m k (its O(n m k)).
* :func:`plot_constructions`: a picture like the paper's Figure 2 of the three
  constructions: states coloured by type (W white, B black, G gray), F solid, E dashed,
  R dotted.

Both write the PNG atomically (temp file + ``os.replace``) and return its path.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

from ramrl.errors import ValidationError  # noqa: E402

__all__ = ["plot_constructions", "plot_scaling"]

_STYLE = {
    "ram-rmax": ("tab:blue", "o", "-"),
    "explorer": ("tab:cyan", "s", "-"),
    "eta-only": ("tab:red", "^", "-"),
    "kappa-only": ("tab:orange", "v", "-"),
    "rmax": ("tab:purple", "D", "--"),
    "q-learning": ("tab:green", "x", "--"),
}


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
        os.chmod(tmp, 0o644)       # mkstemp makes 0600; a figure is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def plot_scaling(df: pd.DataFrame, path: str | os.PathLike,
                 slopes: pd.DataFrame | None = None) -> Path:
    """Steps to the goal vs n, per learner, one panel per m.

    Args:
        df: the rows of ``scaling.parquet`` (columns agent, variant, n, m, k, seed,
            steps_to_goal, censored).
        path: the PNG to write.
        slopes: :func:`ramrl.experiments.lower_bounds.fit_slopes` of ``df`` (computed if
            omitted).

    Returns:
        The path written.
    """
    need = {"agent", "variant", "n", "m", "k", "seed", "steps_to_goal", "censored"}
    if not need <= set(df.columns):
        raise ValidationError(f"df lacks columns {sorted(need - set(df.columns))}")
    if slopes is None:
        from ramrl.experiments.lower_bounds import fit_slopes

        slopes = fit_slopes(df)
    fit = {(r.agent, r.variant): r.n_exponent for r in slopes.itertuples()}
    ms = sorted(df["m"].unique())
    fig, axes = plt.subplots(1, len(ms), figsize=(6.2 * len(ms), 5), squeeze=False)
    for ax, m in zip(axes[0], ms, strict=True):
        sub = df[df["m"] == m]
        for (agent, variant), g in sub.groupby(["agent", "variant"], sort=False):
            stats = g.groupby("n")["steps_to_goal"].agg(["mean", "min", "max", "count"])
            color, marker, line = _STYLE.get(agent, ("k", ".", "-"))
            if variant == "kappa-known" and agent in ("rmax", "q-learning"):
                line = ":"
            slope = fit.get((agent, variant), np.nan)
            censored = int(g["censored"].sum())
            label = f"{agent} [{variant}]  slope {slope:.2f}"
            if censored:
                label += f" ({censored} censored)"
            ax.plot(stats.index, stats["mean"], marker=marker, linestyle=line, color=color,
                    label=label)
            ax.fill_between(stats.index, stats["min"], stats["max"], color=color, alpha=0.08)
        n = np.array(sorted(sub["n"].unique()), dtype=float)
        k = int(sub["k"].iloc[0]) if len(sub) else 3
        ax.plot(n, m * n**2, color="black", linewidth=2.5, alpha=0.35,
                label=r"$m\,n^2$ (paper: $\Omega(mn^2)$)")
        ax.plot(n, n * m * k, color="gray", linewidth=2.5, alpha=0.5, linestyle="-.",
                label=r"$n\,m\,k$ (paper: $O(nmk)$)")
        seeds = sub.groupby(["agent", "variant"])["seed"].nunique()
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("n (states)")
        ax.set_ylabel("steps until the goal is first reached")
        ax.set_title(f"m = {m} actions, k = {k} types "
                     f"({int(seeds.min()) if len(seeds) else 0} seeds per curve)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper left")
    fig.suptitle("RAM combination locks: mean steps to the goal (min-max shaded); "
                 "slope = fitted exponent of n")
    return _save(fig, path)


def _arc(ax, x0: float, x1: float, y: float, style: str, rad: float, color: str) -> None:
    ax.add_patch(FancyArrowPatch((x0, y), (x1, y), connectionstyle=f"arc3,rad={rad}",
                                 arrowstyle="-|>", mutation_scale=9, linestyle=style,
                                 color=color, linewidth=1.0, shrinkA=9, shrinkB=9))


def plot_constructions(path: str | os.PathLike, n: int = 8, m: int = 3, i_star: int = 4,
                       j_star: int = 2) -> Path:
    """A Figure-2-like drawing of the three constructions, read off their RAMs.

    Each panel shows states s_0 .. s_{n-1} (fill = type: W white, B black, G gray), and
    for each state the edge of each outcome: F (solid), E (dashed), R (dotted, drawn from
    every state back to s_0), with the actions' outcomes t(c, a) listed under the panel.

    Args:
        path: the PNG to write.
        n, m, i_star, j_star: the lock drawn (small, so that it stays legible).

    Returns:
        The path written.
    """
    from ramrl.envs.combination_lock import (
        OUTCOME_NAMES,
        TYPE_NAMES,
        VARIANTS,
        lock_ram,
    )

    fig, axes = plt.subplots(len(VARIANTS), 1, figsize=(1.2 * n + 1, 3.3 * len(VARIANTS)))
    knows = {"eta-known": "learner knows eta, not kappa",
             "kappa-known": "learner knows kappa, not eta",
             "both-known": "learner knows kappa and eta (same dynamics as kappa-known)"}
    fills = {0: "white", 1: "black", 2: "0.65"}

    def bend(distance: int, base: float, per: float) -> float:
        # arc3's peak is rad * distance / 2 away from the chord: keep it base + per * d.
        return 2 * (base + per * distance) / max(distance, 1)

    for ax, variant in zip(axes, VARIANTS, strict=True):
        ram = lock_ram(n, m, variant, i_star, j_star)
        ax.set_xlim(-0.6, n - 0.4)
        ax.set_ylim(-1.75, 1.3)
        ax.set_aspect("equal")
        ax.axis("off")
        for s in range(n):
            c = int(ram.kappa[s])
            ax.add_patch(plt.Circle((s, 0), 0.22, facecolor=fills[c], edgecolor="black",
                                    zorder=3))
            ax.text(s, 0.3, f"$s_{{{s}}}$", ha="center", fontsize=9, zorder=4)
            ax.text(s, 0, TYPE_NAMES[c], ha="center", va="center", fontsize=8, zorder=4,
                    color="white" if c == 1 else "black")
            if ram.terminal_states[s]:
                continue
            f, e = int(ram.eta[s, 0]), int(ram.eta[s, 1])
            if f == s:
                ax.annotate("", xy=(s + 0.1, 0.2), xytext=(s - 0.1, 0.2),
                            arrowprops={"arrowstyle": "-|>", "color": "black",
                                        "connectionstyle": "arc3,rad=-2.2"})
            else:
                _arc(ax, s, f, 0.0, "solid", 0.0, "black")
            # E edges only where some action of the state's type gives E.
            if (ram.t[ram.kappa[s], :, 1] > 0).any():
                color = "tab:red" if e == n - 1 else "tab:blue"
                if e != s:
                    rad = bend(abs(e - s), 0.2, 0.1)
                    _arc(ax, s, e, 0.0, "dashed", rad if e > s else -rad, color)
                else:
                    ax.text(s, -0.38, "E: self", ha="center", fontsize=6, color=color)
            if s > 0:
                _arc(ax, s, 0, 0.0, "dotted", bend(s, 0.25, 0.1), "0.4")
        rows = []
        for c in range(2):
            outs = [OUTCOME_NAMES[int(np.argmax(ram.t[c, a]))] for a in range(m)]
            rows.append(f"t({TYPE_NAMES[c]}, .) = " + ", ".join(
                f"a{a}->{o}" for a, o in enumerate(outs)))
        ax.text(-0.5, -1.7, "   ".join(rows) + f"     (i* = {i_star}, j* = {j_star})",
                fontsize=8)
        ax.set_title(f"{variant}: {knows[variant]}", fontsize=10, loc="left")
    fig.text(0.02, 0.01, "F forward (solid; self-loop at s_{n-2}), E to the goal end (dashed; "
             "red = reaches the goal, blue = back to s_0), R reset (dotted)", fontsize=8)
    return _save(fig, path)
