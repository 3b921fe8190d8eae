"""The report's figures in the paper's form (PNG, matplotlib's Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from backend.reproduction.metrics import Curve


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def learning_curves(
    curves: dict[str, Curve],
    *,
    reference: float | None,
    title: str,
    path: Path,
    ylim: tuple[float, float] | None = None,
) -> Path:
    """One panel per algorithm, as Figs. 4-6, 8 and 10: the mean (thick), min and max over runs (thin),
    the 95% confidence interval of the mean (shaded), and the near-optimal return (dashed) if known."""
    names = list(curves)
    cols = 2 if len(names) > 1 else 1
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.4 * rows), squeeze=False, sharey=True)
    for ax, name in zip(axes.flat, names, strict=False):
        c = {
            k: np.asarray(curves[name][k], dtype=float)
            for k in ("time", "mean", "min", "max", "ci_low", "ci_high")
        }
        c["runs"] = curves[name]["runs"]
        t = c["time"]  # (a CI of one run is undefined: null in JSON, NaN here, not drawn)
        ax.fill_between(
            t, c["ci_low"], c["ci_high"], color="tab:blue", alpha=0.3, lw=0, label="95% CI of mean"
        )
        ax.plot(t, c["min"], color="tab:blue", lw=0.7, label="min / max")
        ax.plot(t, c["max"], color="tab:blue", lw=0.7)
        ax.plot(t, c["mean"], color="navy", lw=2.2, label=f"mean of {c['runs']} runs")
        if reference is not None:
            ax.axhline(reference, color="k", ls="--", lw=1, label="near-optimal")
        ax.set_title(name)
        ax.set_xlabel("interaction time [s]")
        ax.set_ylabel("average return over X0")
        ax.grid(alpha=0.3)
        if ylim is not None:
            ax.set_ylim(*ylim)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    axes.flat[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def trajectory(
    rollout: dict[str, Any], *, state_names: list[str], action_names: list[str], title: str, path: Path
) -> Path:
    """States and actions of a greedy rollout against time, as Figs. 7 and 11."""
    t = np.asarray(rollout["t"])
    states = np.asarray(rollout["states"])
    actions = np.asarray(rollout["actions"])
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    angle_idx = [i for i, n in enumerate(state_names) if "dot" not in n and "vel" not in n]
    vel_idx = [i for i in range(len(state_names)) if i not in angle_idx]
    for i in angle_idx:
        # unwrapped, as the paper draws it: full rotations add multiples of 2π instead of jumping
        axes[0].plot(t, np.unwrap(states[:, i]), label=state_names[i])
    for i in vel_idx:
        axes[1].plot(t, states[:, i], label=state_names[i])
    for j in range(actions.shape[1]):
        axes[2].step(t[:-1], actions[:, j], where="post", label=action_names[j], lw=0.8)
    for ax, label in zip(axes, ("angle [rad]", "velocity [rad/s]", "action"), strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("t [s]")
    fig.suptitle(title)
    return _save(fig, path)


def catch_rate(
    rates: np.ndarray, *, title: str, path: Path, greedy: tuple[list[int], list[float]] | None = None
) -> Path:
    """Fraction of runs catching each learning shot (shots on target only), with a 5-shot moving average,
    and the greedy policy's catch rate on the evaluation shots after l shots."""
    shots = np.arange(1, rates.shape[1] + 1)
    with np.errstate(invalid="ignore"):
        per_shot = np.nanmean(rates, axis=0)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(shots, per_shot, "o", ms=3, color="tab:blue", label=f"per shot ({rates.shape[0]} runs)")
    window = 5
    if shots.size >= window:
        smooth = np.convolve(np.nan_to_num(per_shot), np.ones(window) / window, mode="valid")
        ax.plot(shots[window - 1 :], smooth, color="navy", lw=2, label=f"{window}-shot moving average")
    if greedy is not None and greedy[0]:
        ax.plot(greedy[0], greedy[1], "s-", color="tab:orange", ms=4, label="greedy policy on X0's shots")
    ax.axvline(25.5, color="gray", ls=":", lw=1, label="easy missions end")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("shot (learning trial)")
    ax.set_ylabel("catch rate")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def policy_map(policy: dict[str, Any], samples: list[list[float]], *, title: str, path: Path) -> Path:
    """The greedy action over the two state variables with the visited samples on top, as Fig. 13."""
    x, y = np.asarray(policy["x"]), np.asarray(policy["y"])
    action = np.asarray(policy["action"])
    fig, ax = plt.subplots(figsize=(6, 4.6))
    mesh = ax.pcolormesh(x, y, action.T, shading="auto", cmap="coolwarm")
    fig.colorbar(mesh, ax=ax, label="greedy action")
    if samples:
        pts = np.asarray(samples)
        dims = policy["dims"]
        ax.plot(pts[:, dims[0]], pts[:, dims[1]], ".", color="k", ms=1.5, alpha=0.5, label="visited samples")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel(policy["names"][0])
    ax.set_ylabel(policy["names"][1])
    ax.set_title(title)
    return _save(fig, path)


def overlaid(
    curves: dict[str, Curve], *, reference: float | None, title: str, path: Path, ylabel: str = ""
) -> Path:
    """Several variants in one panel: each mean with its 95% CI band, the near-optimal return dashed."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colours = plt.get_cmap("tab10")
    for i, (name, curve) in enumerate(curves.items()):
        t = np.asarray(curve["time"], dtype=float)
        low = np.asarray(curve["ci_low"], dtype=float)
        high = np.asarray(curve["ci_high"], dtype=float)
        ax.fill_between(t, low, high, color=colours(i), alpha=0.2, lw=0)
        ax.plot(
            t,
            np.asarray(curve["mean"], dtype=float),
            color=colours(i),
            lw=1.8,
            label=f"{name} ({curve['runs']})",
        )
    if reference is not None:
        ax.axhline(reference, color="k", ls="--", lw=1, label="near-optimal")
        ax.axhline(reference - 0.05 * abs(reference), color="k", ls=":", lw=0.8, label="within 5%")
    ax.set_xlabel("interaction time [s]")
    ax.set_ylabel(ylabel or "average return over X0")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def against_compute(
    series: dict[str, tuple[np.ndarray, np.ndarray]], *, reference: float | None, title: str, path: Path
) -> Path:
    """Return against the CPU seconds learning took (log scale): for each variant, (runs × points) CPU
    seconds and returns at its evaluations; the mean return with its 95% t-interval over runs, at the
    median CPU time of the runs at that evaluation."""
    from scipy import stats

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colours = plt.get_cmap("tab10")
    for i, (name, (cpu, returns)) in enumerate(series.items()):
        x = np.median(cpu, axis=0)
        keep = x > 0  # the evaluation before any learning sits at 0 s: off a log axis
        mean = returns.mean(axis=0)
        n = returns.shape[0]
        half = stats.t.ppf(0.975, n - 1) * returns.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else 0 * mean
        ax.fill_between(x[keep], (mean - half)[keep], (mean + half)[keep], color=colours(i), alpha=0.2, lw=0)
        ax.plot(x[keep], mean[keep], color=colours(i), lw=1.8, label=f"{name} ({n})")
    if reference is not None:
        ax.axhline(reference, color="k", ls="--", lw=1, label="near-optimal")
        ax.axhline(reference - 0.05 * abs(reference), color="k", ls=":", lw=0.8, label="within 5%")
    ax.set_xscale("log")
    ax.set_xlabel("CPU time of learning (trials and learning stages) [s], one core")
    ax.set_ylabel("average return over X0")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title)
    return _save(fig, path)
