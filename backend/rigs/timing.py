"""What a rig trial's time really was, transition by transition, from the rig's own counter and clock.

The learner fits x_{k+1} = f(x_k, u_k) over one sampling period. A stored transition is that only when the
state it ends in is the very next the rig sampled (its counter k went up by one) and the rig's clock says
one period passed (within half a period). Where not — a state that never reached the lab (the lab stalled,
or the network lost it), a rig that woke late or caught up on a fixed grid — the transition is stored with
what happened and kept out of replay. A counter that jumps further than the rig's watchdog allows is no
trial the lab can vouch for: it is a fault, and nothing of it is learned from.

Deadlines: a deadline is missed when the action answering a state did not reach the rig before its next
sample — by the rig's own count (its ``missed`` in the control reply) where it keeps one, else by the lab's
clock (the next state came before the action went out) — and for every state the lab never saw. The
fraction is over the states the rig sampled, so it never passes 100%."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

PERIOD_TOLERANCE = 0.5
"""A transition's rig-clock length may be off one period by this fraction of it (the emulator flags an
overrun past 0.1)."""
KEPT = 50
"""Broken transitions and miss times listed per trial: enough to place them, bounded for the database."""


@dataclass
class TrialTiming:
    ts: float
    """The plant's sampling period, s."""
    jump_limit: int
    """Sampling periods one transition may span before the trial is a fault (the rig's watchdog count)."""
    latencies: list[float] = field(default_factory=list)
    arrivals: list[float] = field(default_factory=list)
    broken: list[dict[str, Any]] = field(default_factory=list)
    broken_count: int = 0
    missed_states: int = 0
    lab_late: int = 0
    missed_at: list[float] = field(default_factory=list)
    overruns: int = 0
    applied_differs: int = 0

    def answered(self, latency: float, *, next_state_came_first: bool, rig_time: float) -> None:
        """The lab sent its action ``latency`` s after the state arrived (``next_state_came_first``: late)."""
        self.latencies.append(latency)
        if next_state_came_first:
            self.lab_late += 1
            self._miss_at(rig_time)

    def transition(self, tau: int, k: int, k_next: int, rig_time: float, rig_time_next: float) -> str | None:
        """Judge the transition from state ``k`` to ``k_next``; why it is not one sampling period, or None.
        Raises ``CounterJump`` when it spans more periods than ``jump_limit``."""
        periods = k_next - k
        period = rig_time_next - rig_time
        if periods > self.jump_limit:
            raise CounterJump(
                f"the rig's sample counter jumped from {k} to {k_next} ({periods} periods, more than its "
                f"watchdog's {self.jump_limit}): the trial's timing cannot be vouched for"
            )
        why = None
        if periods != 1:
            self.missed_states += periods - 1
            self._miss_at(rig_time_next)
            why = f"spans {periods} sampling periods: states {k + 1}…{k_next - 1} never reached the lab"
        elif abs(period - self.ts) > PERIOD_TOLERANCE * self.ts:
            why = f"lasted {1000 * period:.2f} ms by the rig's clock, not one period of {1000 * self.ts:g} ms"
        if why is not None:
            self.broken_count += 1
            if len(self.broken) < KEPT:
                self.broken.append(
                    {"tau": tau, "k": k, "periods": periods, "period_ms": round(1000 * period, 3), "why": why}
                )
        return why

    def _miss_at(self, rig_time: float) -> None:
        if len(self.missed_at) < KEPT:
            self.missed_at.append(round(rig_time, 4))

    def summary(self, *, rig_late_actions: int | None, verified: bool) -> dict[str, Any]:
        """The trial's timing record (stored with its trajectory)."""
        lat = np.array(self.latencies) * 1000
        periods = np.diff(np.array(self.arrivals)) * 1000 if len(self.arrivals) > 1 else np.zeros(0)
        # the rig's count, bounded by the actions the lab sent in the trial (a rig that counted stragglers of
        # an earlier one cannot make it more than 100%)
        late = self.lab_late if rig_late_actions is None else min(rig_late_actions, len(self.latencies))
        return {
            "samples": len(self.latencies),
            "latency_ms_p50": float(np.percentile(lat, 50)) if lat.size else None,
            "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None,
            "latency_ms_max": float(lat.max()) if lat.size else None,
            "period_ms_mean": float(periods.mean()) if periods.size else None,
            "jitter_ms_std": float(periods.std()) if periods.size else None,
            "jitter_ms_max": float(np.abs(periods - 1000 * self.ts).max()) if periods.size else None,
            "missed_deadlines": int(late + self.missed_states),
            "deadlines": len(self.latencies) + self.missed_states,
            "late_actions": int(late),
            "late_actions_by": "rig" if rig_late_actions is not None else "lab",
            "missed_states": self.missed_states,
            "missed_at_rig_time": list(self.missed_at),
            "broken_transitions": self.broken_count,
            "broken": list(self.broken),
            "rig_overruns": self.overruns,
            "applied_differs": self.applied_differs if verified else None,
            "rig_late_actions": rig_late_actions,
            "actions": "applied" if verified else "sent (protocol 1: unverified)",
        }

    @staticmethod
    def over_limit(record: dict[str, Any], limit: float, what: str) -> str | None:
        """Why the deadlines missed in ``what`` break the limit (the session pauses), or None."""
        missed, deadlines = record["missed_deadlines"], record["deadlines"]
        if not deadlines or missed <= limit * deadlines:
            return None
        return (
            f"{missed} of {deadlines} deadlines missed in {what} ({record['late_actions']} actions late by the "
            f"{record['late_actions_by']}'s count, {record['missed_states']} states never answered; "
            f"{100 * missed / deadlines:.1f}% > {100 * limit:g}%)"
        )


class CounterJump(Exception):  # noqa: N818 (it reads as what happened)
    """A rig's counter jumped further than its watchdog allows within a trial."""
