"""The paper's Section IV claims as records: what the paper says, how the lab measures it, the figures
measured (``metric``, from ``metrics.py``), how they are written, and the threshold that decides the verdict
(reproduced / not reproduced / not checked). ``CHECKS[suite](results)`` checks a suite's claims."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.reproduction import metrics as m
from backend.reproduction.metrics import Results
from backend.reproduction.suites import ER_VARIANTS

Figures = dict[str, Any]
"""A claim's measured figures, by name."""


@dataclass(frozen=True)
class Claim:
    """A checked claim, as the report's table shows it."""

    paper: str
    measure: str
    measured: str
    verdict: str
    note: str = ""


@dataclass(frozen=True)
class PaperClaim:
    """One claim of the paper and how it is checked."""

    paper: str
    """What the paper says."""
    measure: str
    """How the lab measures it."""
    metric: Callable[[Results], Figures | None]
    """The figures measured on a suite's results; None where the suite has nothing to measure it on."""
    shown: Callable[[Figures], str]
    """The figures, as the report writes them."""
    threshold: Callable[[Figures], bool] | None
    """Whether the figures bear the claim out; None: reported, not checked."""
    note: str | Callable[[Figures], str] = ""

    def check(self, results: Results) -> Claim | None:
        figures = self.metric(results)
        if figures is None:
            return None
        verdict = "not checked" if self.threshold is None else _verdict(self.threshold(figures))
        note = self.note(figures) if callable(self.note) else self.note
        return Claim(self.paper, self.measure, self.shown(figures), verdict, note)


def _verdict(ok: bool) -> str:
    return "reproduced" if ok else "not reproduced"


def checker(claims: list[PaperClaim]) -> Callable[[Results], list[Claim]]:
    def check(results: Results) -> list[Claim]:
        return [c for c in (claim.check(results) for claim in claims) if c is not None]

    return check


def _reference(results: Results) -> float:
    return float(results["reference"]["mean_return"])


def _er_rollouts(results: Results) -> list[dict[str, Any]]:
    return list(results["experiments"]["er"].get("rollouts") or [])


# --- pendulum (Figs. 4-7) ------------------------------------------------------------------------------
def _reliably_good(name: str, who: str, at60: float, at300: float) -> PaperClaim:
    def metric(results: Results) -> Figures:
        curve, ref = m.curves(results)[name], _reference(results)
        low = curve["ci_low"][-1] if curve["time"] and curve["time"][-1] >= 300 - 1e-9 else None
        return {
            "g60": m.gap(m.mean_at(curve, 60), ref),
            "g300": m.gap(m.mean_at(curve, 300), ref),
            "g300_edge": math.nan if low is None else m.gap(float(low), ref),
        }

    def edge_note(f: Figures) -> str:
        passes = f["g60"] <= at60 and f["g300"] <= at300
        if passes and not f["g300_edge"] <= at300:
            return f"the mean passes, the lower edge of its 95% CI at 300 s ({m.percent(f['g300_edge'])}) does not"
        return ""

    return PaperClaim(
        f"{who} reliably performs well after 60 s of interaction (Fig. 4)",
        f"{name}: mean within {at60:.0%} of near-optimal at 60 s and {at300:.1%} at 300 s",
        metric,
        lambda f: (
            f"{m.percent(f['g60'])} at 60 s, {100 * f['g300']:.2f}% at 300 s "
            f"(CI edge {m.percent(f['g300_edge'])})"
        ),
        lambda f: f["g60"] <= at60 and f["g300"] <= at300,
        edge_note,
    )


def _er_finals(results: Results) -> dict[str, float]:
    curves = m.curves(results)
    return {n: curves[n]["mean"][-1] for n in ER_VARIANTS}


def _sarsa_lambda(results: Results) -> Figures | None:
    curves, ref = m.curves(results), _reference(results)
    sarsa = curves.get("sarsa-lambda")
    if sarsa is None:
        return None
    er_time = max(filter(None, (m.time_within(curves[n], ref, 0.05) for n in ER_VARIANTS)), default=None)
    best = int(np.argmax(sarsa["mean"]))
    return {
        "best": sarsa["mean"][best],
        "best_at": sarsa["time"][best],
        "t5": m.time_within(sarsa, ref, 0.05),
        "er_t5": er_time,
        "final": sarsa["mean"][-1],
        "final_gap": m.gap(sarsa["mean"][-1], ref),
        "worse": sarsa["mean"][-1] < min(_er_finals(results).values()),
    }


def _q_lambda(results: Results) -> Figures | None:
    qlam = m.curves(results).get("q-lambda")
    if qlam is None:
        return None
    failed = [f for e in results["experiments"].values() for f in e["failed"] if f["algorithm"] == "q-lambda"]
    return {
        "initial": qlam["mean"][0],
        "best": max(qlam["mean"]),
        "final": qlam["mean"][-1],
        "failed": len(failed),
        "diverged": bool(failed)
        or qlam["mean"][-1] < qlam["mean"][0]
        or not np.all(np.isfinite(qlam["mean"])),
    }


def _lspi(results: Results) -> Figures | None:
    curves, ref = m.curves(results), _reference(results)
    lspi = curves.get("lspi-online")
    if lspi is None:
        return None
    # "near-optimal" as the ER-Q variants reach it at 300 s: within 2.5%
    er_q = [m.time_within(curves[n], ref, 0.025) for n in ER_VARIANTS[:2]]
    return {
        "t25": m.time_within(lspi, ref, 0.025),
        "t5": m.time_within(lspi, ref, 0.05),
        "er_first": min((t for t in er_q if t is not None), default=None),
        "final_gap": m.gap(lspi["mean"][-1], ref),
    }


def _swing_up(results: Results) -> Figures | None:
    rollouts = _er_rollouts(results)
    if not rollouts:
        return None
    times = [m.settle_time(r) for r in rollouts]
    done = sorted(t for t in times if t is not None)
    up = [r["return"] for r, t in zip(rollouts, times, strict=True) if t is not None]
    stuck = [r["return"] for r, t in zip(rollouts, times, strict=True) if t is None]
    returns = f"mean return {np.mean(up):.0f} swinging up" if up else ""
    if stuck:
        returns += f", {np.mean(stuck):.0f} for the {len(stuck)} that stay down"
    return {
        "done": done,
        "runs": len(times),
        "median": float(np.median(done)) if len(done) == len(times) else None,
        "first": times[0],
        "horizon": rollouts[0]["t"][-1],
        "returns": returns,
    }


def _show_swing_up(f: Figures) -> str:
    span = f"{f['done'][0]:.2f}-{f['done'][-1]:.2f} s" if f["done"] else "n/a"
    median = "n/a" if f["median"] is None else f"{f['median']:.2f} s"
    first = "never" if f["first"] is None else f"{f['first']:.2f} s"
    return (
        f"{len(f['done'])} of {f['runs']} runs swing up within {f['horizon']:.0f} s ({span}; median "
        f"{median}; {f['returns']}); the run drawn: {first}"
    )


PENDULUM = [
    *(
        _reliably_good(name, who, at60, at300)
        for names, at60, at300, who in (
            (ER_VARIANTS[:2], 0.06, 0.025, "ER-Q-learning"),
            (ER_VARIANTS[2:], 0.09, 0.05, "ER-SARSA"),
        )
        for name in names
    ),
    PaperClaim(
        "ER-Q-learning is slightly but significantly better than ER-SARSA",
        "final mean of each ER-Q variant above its ER-SARSA counterpart",
        lambda results: {"finals": _er_finals(results)},
        lambda f: ", ".join(f"{n} {f['finals'][n]:.1f}" for n in ER_VARIANTS),
        lambda f: all(
            f["finals"][q] > f["finals"][s] for q, s in zip(ER_VARIANTS[:2], ER_VARIANTS[2:], strict=True)
        ),
    ),
    PaperClaim(
        "SARSA(λ) (α = 0.1, λ = 0.9) learns much slower, best after about 800 s, and ends worse (Fig. 5)",
        "time of its best mean; time to within 5%; final mean below every ER variant's",
        _sarsa_lambda,
        lambda f: (
            f"best {f['best']:.1f} at {f['best_at']:.0f} s; within 5%: {m.seconds(f['t5'])} "
            f"(ER: {m.seconds(f['er_t5'])}); final {f['final']:.1f} ({m.percent(f['final_gap'])} off)"
        ),
        lambda f: f["worse"] and (f["t5"] is None or f["er_t5"] is None or f["t5"] > 2 * f["er_t5"]),
    ),
    PaperClaim(
        "Q(λ) diverges (so the paper does not show it)",
        "a failed run, a non-finite return, or a final mean below the initial one",
        _q_lambda,
        lambda f: (
            f"initial {f['initial']:.1f}, best {f['best']:.1f}, final {f['final']:.1f}; "
            f"{f['failed']} failed runs"
        ),
        lambda f: bool(f["diverged"]),
        lambda f: (
            "" if f["diverged"] else "Q(λ) here keeps learning, slowly, like SARSA(λ): see the note below."
        ),
    ),
    PaperClaim(
        "LSPI reaches near-optimal after about 300 s, later than ER (Fig. 6)",
        "time for the mean to get within 2.5% of near-optimal (150-450 s counts as about 300 s), "
        "against the faster ER-Q variant's",
        _lspi,
        lambda f: (
            f"LSPI {m.seconds(f['t25'])} (within 5%: {m.seconds(f['t5'])}); ER-Q {m.seconds(f['er_first'])}; "
            f"final {m.percent(f['final_gap'])} off"
        ),
        lambda f: (
            f["t25"] is not None
            and 150 <= f["t25"] <= 450
            and (f["er_first"] is None or f["t25"] >= f["er_first"])
        ),
    ),
    PaperClaim(
        "From pointing down, the ER-Q policy swings the pendulum up and stabilises it in about 1 s (Fig. 7)",
        "greedy rollout from [-π, 0] of every er-q-samples run: time after which |θ| < 0.2 rad for good; "
        "median over runs ≤ 1.5 s",
        _swing_up,
        _show_swing_up,
        lambda f: f["median"] is not None and f["median"] <= 1.5,
    ),
]


# --- manipulator (Figs. 10-11) ----------------------------------------------------------------------------
def _er_best(results: Results) -> float:
    curves = m.curves(results)
    return max(max(curves[n]["mean"]) for n in ER_VARIANTS)


def _good_times(results: Results) -> Figures:
    curves, best = m.curves(results), _er_best(results)
    return {"good": {n: m.time_within(curves[n], best, 0.20) for n in ER_VARIANTS}}


def _classic(results: Results) -> Figures | None:
    curves, best = m.curves(results), _er_best(results)
    classic = [n for n in ("q-lambda", "sarsa-lambda") if n in curves]
    if not classic:
        return None
    return {"finals": {n: curves[n]["mean"][-1] for n in classic}, "best": best}


def _stabilises(results: Results) -> Figures | None:
    rollouts = _er_rollouts(results)
    if not rollouts:
        return None
    settled, opposite = [], []
    for r in rollouts:
        states, t = np.array(r["states"]), np.array(r["t"])
        angles = np.angle(np.exp(1j * states[:, [0, 2]]))  # wrapped: θ₂ = −2π is the origin too
        tail = t >= t[-1] - 2.0
        settled.append(float(np.sqrt(np.mean(angles[tail] ** 2))) < 0.5)
        start = t <= 1.0
        opposite.append(float(np.mean(states[start, 1] * states[start, 3])) < 0)
    return {"settled": sum(settled), "opposite": sum(opposite), "runs": len(rollouts)}


def _trajectories_faster(f: Figures) -> bool:
    good = f["good"]
    pairs = (("er-q-samples", "er-q-trajectories"), ("er-sarsa-samples", "er-sarsa-trajectories"))
    return all((good[tr] or math.inf) <= (good[sa] or math.inf) for sa, tr in pairs)


MANIPULATOR = [
    PaperClaim(
        "The ER algorithms reach a good performance after 400-800 s (Fig. 10)",
        "time after which each ER variant's mean stays within 20% of the best mean any ER variant reached",
        _good_times,
        lambda f: ", ".join(f"{n} {m.seconds(t)}" for n, t in f["good"].items()),
        lambda f: all(t is not None and t <= 800 for t in f["good"].values()),
    ),
    PaperClaim(
        "Replaying whole trajectories learns faster than replaying separate samples",
        "time to stay good (as above): trajectories ≤ samples, for Q-learning and for SARSA",
        _good_times,
        lambda f: (
            f"Q: {m.seconds(f['good']['er-q-trajectories'])} vs {m.seconds(f['good']['er-q-samples'])}; "
            f"SARSA: {m.seconds(f['good']['er-sarsa-trajectories'])} vs {m.seconds(f['good']['er-sarsa-samples'])}"
        ),
        _trajectories_faster,
    ),
    PaperClaim(
        "ER-SARSA converges more reliably than ER-Q-learning",
        "spread (max − min over runs) over the second half, SARSA below Q for both replay kinds",
        lambda results: {"spreads": {n: m.spread(m.curves(results)[n]) for n in ER_VARIANTS}},
        lambda f: ", ".join(f"{n} {v:.1f}" for n, v in f["spreads"].items()),
        lambda f: (
            f["spreads"]["er-sarsa-samples"] < f["spreads"]["er-q-samples"]
            and f["spreads"]["er-sarsa-trajectories"] < f["spreads"]["er-q-trajectories"]
        ),
    ),
    PaperClaim(
        'ER-Q-learning shows a "dip": good fast, then worse, then recovering',
        "largest drop of the mean after its first good point, relative to |best|",
        lambda results: {"dips": {n: m.dip(m.curves(results)[n]) for n in ER_VARIANTS[:2]}},
        lambda f: ", ".join(f"{n} {m.percent(d)}" for n, d in f["dips"].items()),
        lambda f: any(d > 0.10 for d in f["dips"].values()),
        "a drop over 10% of |best| counts as a dip",
    ),
    PaperClaim(
        "Classic Q-learning and SARSA fail to reach a good solution",
        "final mean of q-lambda and sarsa-lambda not within 10% of the ER best",
        _classic,
        lambda f: ", ".join(
            f"{n} {v:.1f} ({m.percent(m.gap(v, f['best']))} off)" for n, v in f["finals"].items()
        ),
        lambda f: all(m.gap(v, f["best"]) > 0.10 for v in f["finals"].values()),
    ),
    PaperClaim(
        "From [π, 0, π, 0] the ER-Q (trajectories) policy pushes the links in opposite directions, "
        "then stabilises them at the origin (Fig. 11)",
        "greedy rollout of every er-q-trajectories run for 5 s: links moving in opposite directions in "
        "the first second; RMS angle over the last 2 s below 0.5 rad (the discrete actions chatter)",
        _stabilises,
        lambda f: (
            f"opposite directions in {f['opposite']} of {f['runs']} runs; near the origin in "
            f"{f['settled']} of {f['runs']}"
        ),
        lambda f: f["settled"] > f["runs"] / 2 and f["opposite"] > f["runs"] / 2,
    ),
]


# --- goalkeeper ------------------------------------------------------------------------------------------
def _greedy_catches(results: Results) -> Figures:
    evaluations = results["experiments"]["er"].get("evaluations", {})
    final = m.catch_rates(
        {sid: [{"outcome": o} for o in evs[-1].get("outcomes") or []] for sid, evs in evaluations.items()}
    )
    per_run = np.nanmean(final, axis=1) if final.size else np.zeros(0)
    points, curve = m.greedy_catch_rates(evaluations)
    return {"rate": m.nanmean(final), "per_run": per_run, "points": points, "curve": curve}


def _show_greedy_catches(f: Figures) -> str:
    per_run, points, curve = f["per_run"], f["points"], f["curve"]
    span = (
        f"runs from {m.percent(float(per_run.min()))} to {m.percent(float(per_run.max()))}"
        if per_run.size
        else "no runs"
    )
    initial = (
        f"; θ = 0 catches {m.percent(curve[0])}, after shot {points[len(points) // 2]} "
        f"{m.percent(curve[len(curve) // 2])}"
        if points
        else ""
    )
    return f"{m.percent(f['rate'])} ({span}{initial})"


def _learning_catches(results: Results) -> Figures:
    rates = m.catch_rates(results["experiments"]["er"]["trials"])
    return {"last": m.nanmean(rates[:, -10:]), "first": m.nanmean(rates[:, :10])}


GOALKEEPER = [
    PaperClaim(
        "After 50 shots the goalkeeper reliably catches the ball (ER-SARSA, softmax + inertia, easy missions)",
        "the learned (greedy) policy after shot 50 against the evaluation shots (X0, shots on target), "
        "over all runs: catch rate ≥ 80%",
        _greedy_catches,
        _show_greedy_catches,
        lambda f: math.isfinite(f["rate"]) and f["rate"] >= 0.8,
        "threshold 80%: the paper gives no number",
    ),
    PaperClaim(
        "(the learning trials themselves, with exploration on)",
        "catch rate of the last 10 learning shots on target (guidance is gone after shot 25; softmax and "
        "inertia still explore)",
        _learning_catches,
        lambda f: f"{m.percent(f['last'])} (first 10 shots, mostly guided: {m.percent(f['first'])})",
        None,
        "the paper reports no catch rate during learning",
    ),
]


# --- the real-time pendulum (Fig. 8) ---------------------------------------------------------------------
_OTHERS = ("er-q-samples", "er-sarsa-samples", "er-sarsa-trajectories")


def _converged(results: Results) -> Figures:
    curves = m.curves(results)
    # the plateau, not the last point alone: with 4 runs one noisy final evaluation moved the target by 6%
    times = {n: m.time_within(curves[n], float(np.mean(curves[n]["mean"][-3:])), 0.05) for n in ER_VARIANTS}
    return {"times": times, "others": [times[n] for n in _OTHERS]}


REALTIME_PENDULUM = [
    PaperClaim(
        "ER learns the real-time swing-up within about 100 s of interaction (Fig. 8)",
        "time for the mean to get within 5% of its plateau (the mean of its last 3 evaluations): "
        "ER-Q samples and both ER-SARSA ≤ 150 s",
        _converged,
        lambda f: ", ".join(f"{n} {m.seconds(t)}" for n, t in f["times"].items()),
        lambda f: all(t is not None and t <= 150 for t in f["others"]),
    ),
    PaperClaim(
        "ER-Q-learning on trajectories learns slower than the other three on the real system",
        "its convergence time above each of the others'",
        _converged,
        lambda f: (
            f"{m.seconds(f['times']['er-q-trajectories'])} vs {', '.join(m.seconds(t) for t in f['others'])}"
        ),
        lambda f: (
            f["times"]["er-q-trajectories"] is None
            or all(t is not None and f["times"]["er-q-trajectories"] > t for t in f["others"])
        ),
    ),
    PaperClaim(
        "The controller answers every sample in real time (Ts = 5 ms)",
        "over all trials: state→action latency p99 (median over trials), missed deadlines, rig overruns",
        lambda results: {"timing": m.rig_timing(results)},
        lambda f: str(f["timing"]),
        None,
        "see benchmarks/realtime.py for the deadline figures on this machine",
    ),
]


CHECKS: dict[str, Callable[[Results], list[Claim]]] = {
    "pendulum": checker(PENDULUM),
    "manipulator": checker(MANIPULATOR),
    "goalkeeper": checker(GOALKEEPER),
    "realtime-pendulum": checker(REALTIME_PENDULUM),
}
