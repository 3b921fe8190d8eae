"""Each claim of the paper's Section IV, checked against a suite's results: what the paper says, how it is
measured here, the measured figure, and a verdict (reproduced / not reproduced / not checked)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.reproduction.suites import ER_VARIANTS

Curve = dict[str, Any]
"""One algorithm's aggregated curve: time, mean, min, max, ci_low, ci_high, runs (services.aggregate)."""


@dataclass(frozen=True)
class Claim:
    paper: str
    measure: str
    measured: str
    verdict: str
    note: str = ""


def _verdict(ok: bool | None) -> str:
    return "not checked" if ok is None else ("reproduced" if ok else "not reproduced")


def mean_at(curve: Curve, t: float) -> float:
    times, mean = np.asarray(curve["time"]), np.asarray(curve["mean"])
    if times.size == 0 or t > times[-1] + 1e-9:
        return math.nan
    return float(np.interp(t, times, mean))


def gap(value: float, reference: float) -> float:
    """How far below the reference, as a fraction of |reference|."""
    return (reference - value) / abs(reference)


def time_within(curve: Curve, target: float, fraction: float) -> float | None:
    """First evaluated interaction time at which the mean is within ``fraction`` of ``target``."""
    for t, m in zip(curve["time"], curve["mean"], strict=True):
        if gap(m, target) <= fraction:
            return float(t)
    return None


def _t(value: float | None) -> str:
    return "never" if value is None else f"{value:.0f} s"


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100 * value:.1f}%"


def _curves(results: dict[str, Any]) -> dict[str, Curve]:
    out: dict[str, Curve] = {}
    for entry in results["experiments"].values():
        out.update(entry["curves"])
    return out


def pendulum(results: dict[str, Any]) -> list[Claim]:
    ref = results["reference"]["mean_return"]
    curves = _curves(results)
    claims: list[Claim] = []
    for names, at60, at300, who in (
        (ER_VARIANTS[:2], 0.06, 0.025, "ER-Q-learning"),
        (ER_VARIANTS[2:], 0.09, 0.05, "ER-SARSA"),
    ):
        for name in names:
            g60, g300 = gap(mean_at(curves[name], 60), ref), gap(mean_at(curves[name], 300), ref)
            claims.append(
                Claim(
                    f"{who} reliably performs well after 60 s of interaction (Fig. 4)",
                    f"{name}: mean within {at60:.0%} of near-optimal at 60 s and {at300:.1%} at 300 s",
                    f"{_pct(g60)} at 60 s, {_pct(g300)} at 300 s",
                    _verdict(g60 <= at60 and g300 <= at300),
                )
            )
    finals = {n: curves[n]["mean"][-1] for n in ER_VARIANTS}
    q_better = [finals[q] > finals[s] for q, s in zip(ER_VARIANTS[:2], ER_VARIANTS[2:], strict=True)]
    claims.append(
        Claim(
            "ER-Q-learning is slightly but significantly better than ER-SARSA",
            "final mean of each ER-Q variant above its ER-SARSA counterpart",
            ", ".join(f"{n} {finals[n]:.1f}" for n in ER_VARIANTS),
            _verdict(all(q_better)),
        )
    )
    er_time = max(filter(None, (time_within(curves[n], ref, 0.05) for n in ER_VARIANTS)), default=None)
    sarsa = curves.get("sarsa-lambda")
    if sarsa is not None:
        best_i = int(np.argmax(sarsa["mean"]))
        t5 = time_within(sarsa, ref, 0.05)
        worse = sarsa["mean"][-1] < min(finals.values())
        claims.append(
            Claim(
                "SARSA(λ) (α = 0.1, λ = 0.9) learns much slower, best after about 800 s, and ends worse (Fig. 5)",
                "time of its best mean; time to within 5%; final mean below every ER variant's",
                f"best {sarsa['mean'][best_i]:.1f} at {sarsa['time'][best_i]:.0f} s; within 5%: {_t(t5)} "
                f"(ER: {_t(er_time)}); final {sarsa['mean'][-1]:.1f} ({_pct(gap(sarsa['mean'][-1], ref))} off)",
                _verdict(worse and (t5 is None or er_time is None or t5 > 2 * er_time)),
            )
        )
    qlam = curves.get("q-lambda")
    if qlam is not None:
        failed = [
            f for e in results["experiments"].values() for f in e["failed"] if f["algorithm"] == "q-lambda"
        ]
        diverged = bool(failed) or qlam["mean"][-1] < qlam["mean"][0] or not np.all(np.isfinite(qlam["mean"]))
        claims.append(
            Claim(
                "Q(λ) diverges (so the paper does not show it)",
                "a failed run, a non-finite return, or a final mean below the initial one",
                f"initial {qlam['mean'][0]:.1f}, best {max(qlam['mean']):.1f}, final {qlam['mean'][-1]:.1f}; "
                f"{len(failed)} failed runs",
                _verdict(diverged),
                "" if diverged else "Q(λ) here keeps learning, slowly, like SARSA(λ): see the note below.",
            )
        )
    lspi = curves.get("lspi-online")
    if lspi is not None:
        # "near-optimal" as the ER-Q variants reach it at 300 s: within 2.5%
        t25 = time_within(lspi, ref, 0.025)
        er_q = [time_within(curves[n], ref, 0.025) for n in ER_VARIANTS[:2]]
        er_first = min((t for t in er_q if t is not None), default=None)
        claims.append(
            Claim(
                "LSPI reaches near-optimal after about 300 s, later than ER (Fig. 6)",
                "time for the mean to get within 2.5% of near-optimal (150-450 s counts as about 300 s), "
                "against the faster ER-Q variant's",
                f"LSPI {_t(t25)} (within 5%: {_t(time_within(lspi, ref, 0.05))}); ER-Q {_t(er_first)}; "
                f"final {_pct(gap(lspi['mean'][-1], ref))} off",
                _verdict(t25 is not None and 150 <= t25 <= 450 and (er_first is None or t25 >= er_first)),
            )
        )
    claims.extend(_swing_up(results))
    return claims


def settle_time(rollout: dict[str, Any], band: float = 0.2) -> float | None:
    """First time after which the (wrapped) angle stays within ``band`` of upright to the end."""
    angles = np.array([s[0] for s in rollout["states"]])
    up = np.abs(np.angle(np.exp(1j * angles))) < band
    if not up[-1]:
        return None
    last_out = np.nonzero(~up)[0]
    return float(rollout["t"][last_out[-1] + 1 if last_out.size else 0])


def _swing_up(results: dict[str, Any]) -> list[Claim]:
    rollouts = results["experiments"]["er"].get("rollouts") or []
    if not rollouts:
        return []
    times = [settle_time(r) for r in rollouts]
    done = sorted(t for t in times if t is not None)
    median = float(np.median(done)) if len(done) == len(times) else None
    first = times[0]
    span = f"{done[0]:.2f}-{done[-1]:.2f} s" if done else "n/a"
    up_returns = [r["return"] for r, t in zip(rollouts, times, strict=True) if t is not None]
    stuck_returns = [r["return"] for r, t in zip(rollouts, times, strict=True) if t is None]
    returns = f"mean return {np.mean(up_returns):.0f} swinging up" if up_returns else ""
    if stuck_returns:
        returns += f", {np.mean(stuck_returns):.0f} for the {len(stuck_returns)} that stay down"
    return [
        Claim(
            "From pointing down, the ER-Q policy swings the pendulum up and stabilises it in about 1 s (Fig. 7)",
            "greedy rollout from [-π, 0] of every er-q-samples run: time after which |θ| < 0.2 rad for good; "
            "median over runs ≤ 1.5 s",
            f"{len(done)} of {len(times)} runs swing up within {rollouts[0]['t'][-1]:.0f} s ({span}; median "
            f"{'n/a' if median is None else f'{median:.2f} s'}; {returns}); the run drawn: "
            f"{'never' if first is None else f'{first:.2f} s'}",
            _verdict(median is not None and median <= 1.5),
        )
    ]


def time_good_for_good(curve: Curve, best: float, fraction: float) -> float | None:
    """First evaluated time after which the mean stays within ``fraction`` of ``best`` to the end."""
    good = [gap(m, best) <= fraction for m in curve["mean"]]
    if not good or not good[-1]:
        return None
    i = len(good) - 1
    while i > 0 and good[i - 1]:
        i -= 1
    return float(curve["time"][i])


def manipulator(results: dict[str, Any]) -> list[Claim]:
    curves = _curves(results)
    best = max(max(curves[n]["mean"]) for n in ER_VARIANTS)
    good = {n: time_good_for_good(curves[n], best, 0.20) for n in ER_VARIANTS}
    claims = [
        Claim(
            "The ER algorithms reach a good performance after 400-800 s (Fig. 10)",
            "time after which each ER variant's mean stays within 20% of the best mean any ER variant reached",
            ", ".join(f"{n} {_t(t)}" for n, t in good.items()),
            _verdict(all(t is not None and t <= 800 for t in good.values())),
        )
    ]
    faster = [
        (good[tr] or math.inf) <= (good[sa] or math.inf)
        for sa, tr in (("er-q-samples", "er-q-trajectories"), ("er-sarsa-samples", "er-sarsa-trajectories"))
    ]
    claims.append(
        Claim(
            "Replaying whole trajectories learns faster than replaying separate samples",
            "time to stay good (as above): trajectories ≤ samples, for Q-learning and for SARSA",
            f"Q: {_t(good['er-q-trajectories'])} vs {_t(good['er-q-samples'])}; "
            f"SARSA: {_t(good['er-sarsa-trajectories'])} vs {_t(good['er-sarsa-samples'])}",
            _verdict(all(faster)),
        )
    )

    def spread(n: str) -> float:
        c = curves[n]
        half = len(c["time"]) // 2
        return float(np.mean(np.array(c["max"][half:]) - np.array(c["min"][half:])))

    spreads = {n: spread(n) for n in ER_VARIANTS}
    claims.append(
        Claim(
            "ER-SARSA converges more reliably than ER-Q-learning",
            "spread (max − min over runs) over the second half, SARSA below Q for both replay kinds",
            ", ".join(f"{n} {v:.1f}" for n, v in spreads.items()),
            _verdict(
                spreads["er-sarsa-samples"] < spreads["er-q-samples"]
                and spreads["er-sarsa-trajectories"] < spreads["er-q-trajectories"]
            ),
        )
    )
    dips = {n: _dip(curves[n]) for n in ER_VARIANTS[:2]}
    claims.append(
        Claim(
            'ER-Q-learning shows a "dip": good fast, then worse, then recovering',
            "largest drop of the mean after its first good point, relative to |best|",
            ", ".join(f"{n} {_pct(d)}" for n, d in dips.items()),
            _verdict(any(d > 0.10 for d in dips.values())),
            "a drop over 10% of |best| counts as a dip",
        )
    )
    classic = [n for n in ("q-lambda", "sarsa-lambda") if n in curves]
    if classic:
        finals = {n: curves[n]["mean"][-1] for n in classic}
        claims.append(
            Claim(
                "Classic Q-learning and SARSA fail to reach a good solution",
                "final mean of q-lambda and sarsa-lambda not within 10% of the ER best",
                ", ".join(f"{n} {v:.1f} ({_pct(gap(v, best))} off)" for n, v in finals.items()),
                _verdict(all(gap(v, best) > 0.10 for v in finals.values())),
            )
        )
    rollouts = results["experiments"]["er"].get("rollouts") or []
    if rollouts:
        settled, opposite = [], []
        for r in rollouts:
            states, t = np.array(r["states"]), np.array(r["t"])
            angles = np.angle(np.exp(1j * states[:, [0, 2]]))  # wrapped: θ₂ = −2π is the origin too
            tail = t >= t[-1] - 2.0
            settled.append(float(np.sqrt(np.mean(angles[tail] ** 2))) < 0.5)
            start = t <= 1.0
            opposite.append(float(np.mean(states[start, 1] * states[start, 3])) < 0)
        claims.append(
            Claim(
                "From [π, 0, π, 0] the ER-Q (trajectories) policy pushes the links in opposite directions, "
                "then stabilises them at the origin (Fig. 11)",
                "greedy rollout of every er-q-trajectories run for 5 s: links moving in opposite directions in "
                "the first second; RMS angle over the last 2 s below 0.5 rad (the discrete actions chatter)",
                f"opposite directions in {sum(opposite)} of {len(rollouts)} runs; near the origin in "
                f"{sum(settled)} of {len(rollouts)}",
                _verdict(sum(settled) > len(rollouts) / 2 and sum(opposite) > len(rollouts) / 2),
            )
        )
    return claims


def _dip(curve: Curve) -> float:
    mean = np.asarray(curve["mean"])
    best = mean.max()
    good = np.nonzero(mean >= best - 0.10 * abs(best))[0]
    if good.size == 0:
        return 0.0
    after = mean[good[0] :]
    peak = np.maximum.accumulate(after)
    return float(np.max(peak - after) / abs(best))


def catch_rates(trials: dict[str, list[dict[str, Any]]]) -> np.ndarray:
    """(runs, shots): 1 caught, 0 goal, NaN wide (a shot that misses the goal says nothing of the keeper)."""
    rows = []
    for run in trials.values():
        rows.append(
            [1.0 if t["outcome"] == "caught" else 0.0 if t["outcome"] == "goal" else math.nan for t in run]
        )
    width = max((len(r) for r in rows), default=0)
    return np.array([r + [math.nan] * (width - len(r)) for r in rows])


def greedy_catch_rates(evaluations: dict[str, list[dict[str, Any]]]) -> tuple[list[int], list[float]]:
    """Shot indices l of the evaluations and the greedy policy's catch rate there, over runs."""
    runs = list(evaluations.values())
    if not runs:
        return [], []
    points = [e["l"] for e in runs[0]]
    rates = []
    for i in range(len(points)):
        outcomes = [o for run in runs if i < len(run) for o in run[i].get("outcomes") or [] if o != "wide"]
        rates.append(sum(o == "caught" for o in outcomes) / max(len(outcomes), 1))
    return points, rates


def goalkeeper(results: dict[str, Any]) -> list[Claim]:
    entry = results["experiments"]["er"]
    rates = catch_rates(entry["trials"])
    last = rates[:, -10:]
    rate = float(np.nanmean(last)) if np.isfinite(last).any() else math.nan
    first = float(np.nanmean(rates[:, :10])) if np.isfinite(rates[:, :10]).any() else math.nan
    evaluations = entry.get("evaluations", {})
    final = catch_rates(
        {sid: [{"outcome": o} for o in evs[-1].get("outcomes") or []] for sid, evs in evaluations.items()}
    )
    greedy_rate = float(np.nanmean(final)) if final.size and np.isfinite(final).any() else math.nan
    per_run = np.nanmean(final, axis=1) if final.size else np.zeros(0)
    points, curve = greedy_catch_rates(evaluations)
    span = (
        f"runs from {_pct(float(per_run.min()))} to {_pct(float(per_run.max()))}"
        if per_run.size
        else "no runs"
    )
    initial = (
        f"; θ = 0 catches {_pct(curve[0])}, after shot {points[len(points) // 2]} {_pct(curve[len(curve) // 2])}"
        if points
        else ""
    )
    return [
        Claim(
            "After 50 shots the goalkeeper reliably catches the ball (ER-SARSA, softmax + inertia, easy missions)",
            "the learned (greedy) policy after shot 50 against the evaluation shots (X0, shots on target), "
            "over all runs: catch rate ≥ 80%",
            f"{_pct(greedy_rate)} ({span}{initial})",
            _verdict(math.isfinite(greedy_rate) and greedy_rate >= 0.8),
            "threshold 80%: the paper gives no number",
        ),
        Claim(
            "(the learning trials themselves, with exploration on)",
            "catch rate of the last 10 learning shots on target (guidance is gone after shot 25; softmax and "
            "inertia still explore)",
            f"{_pct(rate)} (first 10 shots, mostly guided: {_pct(first)})",
            "not checked",
            "the paper reports no catch rate during learning",
        ),
    ]


def realtime_pendulum(results: dict[str, Any]) -> list[Claim]:
    curves = _curves(results)
    # the plateau, not the last point alone: with 4 runs one noisy final evaluation moved the target by 6%
    converged = {n: time_within(curves[n], float(np.mean(curves[n]["mean"][-3:])), 0.05) for n in ER_VARIANTS}
    others = [converged[n] for n in ("er-q-samples", "er-sarsa-samples", "er-sarsa-trajectories")]
    timing = _timing(results)
    return [
        Claim(
            "ER learns the real-time swing-up within about 100 s of interaction (Fig. 8)",
            "time for the mean to get within 5% of its plateau (the mean of its last 3 evaluations): "
            "ER-Q samples and both ER-SARSA ≤ 150 s",
            ", ".join(f"{n} {_t(t)}" for n, t in converged.items()),
            _verdict(all(t is not None and t <= 150 for t in others)),
        ),
        Claim(
            "ER-Q-learning on trajectories learns slower than the other three on the real system",
            "its convergence time above each of the others'",
            f"{_t(converged['er-q-trajectories'])} vs {', '.join(_t(t) for t in others)}",
            _verdict(
                converged["er-q-trajectories"] is None
                or all(t is not None and converged["er-q-trajectories"] > t for t in others)
            ),
        ),
        Claim(
            "The controller answers every sample in real time (Ts = 5 ms)",
            "over all trials: state→action latency p99 (median over trials), missed deadlines, rig overruns",
            timing,
            "not checked",
            "see benchmarks/realtime.py for the deadline figures on this machine",
        ),
    ]


def _timing(results: dict[str, Any]) -> str:
    p99, missed, overruns, samples = [], 0, 0, 0
    for entry in results["experiments"].values():
        for run in entry.get("trials", {}).values():
            for trial in run:
                timing = trial.get("timing") or {}
                if timing.get("latency_ms_p99") is not None:
                    p99.append(timing["latency_ms_p99"])
                missed += int(timing.get("missed_deadlines") or 0)
                overruns += int(timing.get("rig_overruns") or 0)
                samples += int(timing.get("samples") or 0)
    if not p99:
        return "no timing stored"
    return (
        f"p99 latency median {np.median(p99):.2f} ms; {missed} missed of {samples} samples"
        f" ({100 * missed / max(samples, 1):.2f}%); the rigs overran {overruns} times"
    )


CHECKS = {
    "pendulum": pendulum,
    "manipulator": manipulator,
    "goalkeeper": goalkeeper,
    "realtime-pendulum": realtime_pendulum,
}
