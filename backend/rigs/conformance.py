"""``erlab rig check``: the protocol's obligations (docs/rig-protocol.md) tried against a live rig.

The check drives the rig: it starts a trial, applies actions beyond the limits (the rig must clip them to
its own limits), goes quiet (the watchdog must fire), sends malformed actions (they must be ignored),
stops it with ``estop`` (``start`` must then be refused until ``arm``). Run it on a rig that no session
uses, with the plant free to move by its action limits for a few seconds.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

import plants
from backend.rigs import protocol as p
from backend.rigs.info import info_problem
from backend.rigs.instances import distinct, rig_instances
from backend.rigs.timing import PERIOD_TOLERANCE


@dataclass
class Result:
    name: str
    passed: bool
    detail: str


class _Wire:
    """A Zenoh view of one rig: its states as they arrive, its control queryable, its action key."""

    def __init__(self, session: zenoh.Session, rig_id: str, prefix: str) -> None:
        self.session = session
        self.keys = p.keys(rig_id, prefix)
        self.cond = threading.Condition()
        self.states: list[tuple[float, p.StateMessage | None, str | None]] = []
        self.sub = session.declare_subscriber(self.keys["state"], self._on_state)
        self.pub = session.declare_publisher(self.keys["action"])
        self.instance = 0
        """The rig instance the check is bound to (protocol 3), named in its actions and commands."""

    def _on_state(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        try:
            entry: tuple[float, p.StateMessage | None, str | None] = (
                now,
                p.decode_state(sample.payload.to_bytes()),
                None,
            )
        except p.ProtocolError as exc:
            entry = (now, None, str(exc))
        with self.cond:
            self.states.append(entry)
            self.cond.notify_all()

    def control(self, cmd: str, **args: Any) -> tuple[bool, Any]:
        if self.instance:
            args = {"instance": p.instance_hex(self.instance), **args}
        for reply in self.session.get(
            self.keys["control"], payload=p.encode_json({"cmd": cmd, **args}), timeout=3.0
        ):
            if reply.ok is not None:
                return True, p.decode_json(reply.ok.payload.to_bytes())
            return False, reply.err.payload.to_bytes().decode(
                errors="replace"
            ) if reply.err is not None else ""
        return False, "no reply"

    def next_state(self, after: int, timeout: float = 1.0) -> p.StateMessage | None:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for _, msg, _ in reversed(self.states):
                    if msg is not None and msg.k > after:
                        return msg
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self.cond.wait(remaining)

    def latest_k(self) -> int:
        with self.cond:
            return next((m.k for _, m, _ in reversed(self.states) if m is not None), -1)

    def since(self, t: float) -> list[p.StateMessage]:
        with self.cond:
            return [m for at, m, _ in self.states if at >= t and m is not None]

    def close(self) -> None:
        self.sub.undeclare()
        self.pub.undeclare()


def run_check(session: zenoh.Session, rig_id: str, prefix: str = p.DEFAULT_PREFIX) -> list[Result]:
    results: list[Result] = []

    def record(name: str, passed: bool, detail: str) -> bool:
        results.append(Result(name, passed, detail))
        return passed

    # a session that has just connected learns the rig's declarations a moment later: ask for a few seconds
    deadline = time.monotonic() + 5.0
    while not (answers := rig_instances(session, p.keys(rig_id, prefix)["info"], 3.0)):
        if time.monotonic() > deadline:
            break
        time.sleep(0.1)
    if not answers:
        record("info reply", False, "no reply to the info query")
        return results
    info = answers[0]
    problem = info_problem(rig_id, info, check_version=False) or ""
    spec = None if problem else plants.spec(info["plant"])
    record(
        "info reply",
        not problem and distinct(answers) == 1,
        problem
        or (
            f"{distinct(answers)} rigs answer for this id"
            if distinct(answers) > 1
            else f"protocol {info['protocol']}, {info['plant']}, Ts {info['ts']} s, watchdog {info['watchdog']}"
        ),
    )
    if spec is None:
        return results
    version = int(info["protocol"])
    record(
        "version fields",
        version in p.SUPPORTED_VERSIONS,
        f"protocol {version}; this lab speaks {list(p.SUPPORTED_VERSIONS)}",
    )
    wire = _Wire(session, rig_id, prefix)
    if version >= 3:
        wire.instance = p.parse_instance(info.get("instance")) or 0
    try:
        _run_obligations(wire, spec, version, int(info["watchdog"]), bool(info["can_teleport"]), record)
    finally:
        wire.control("safe")
        wire.close()
    return results


def _run_obligations(
    wire: _Wire,
    spec: plants.PlantSpec,
    version: int,
    watchdog: int,
    can_teleport: bool,
    record: Callable[[str, bool, str], bool],
) -> None:
    ts = spec.ts
    u_high = spec.action_high
    time.sleep(max(0.5, 60 * ts))  # states while idle
    idle = wire.since(time.monotonic() - max(0.5, 60 * ts) + 0.05)
    ks = [m.k for m in idle]
    increasing = all(b > a for a, b in itertools.pairwise(ks))
    versions = {m.version for m in idle}
    record(
        "states while idle",
        len(idle) > 5 and increasing and versions <= {version},
        f"{len(idle)} states, k strictly increasing: {increasing}, versions {sorted(versions)}",
    )

    ok, status = wire.control("status")
    fields = {"ok", "k", "mode", "missed", "malformed"}
    ok_unknown, _ = wire.control("no-such-command")
    ok_safe, safe = wire.control("safe")
    record(
        "control commands",
        ok
        and isinstance(status, dict)
        and fields <= set(status)
        and not ok_unknown
        and ok_safe
        and safe.get("mode") == "safe",
        f"status fields {sorted(status) if isinstance(status, dict) else status}; unknown command refused: {not ok_unknown}",
    )

    if version >= 2:
        wire.control("arm")
    if can_teleport:
        wire.control("prepare", state=[0.0] * spec.state_dim)
    elif spec.rig_start is None:
        wire.control("prepare")
    started, reply = wire.control("start")
    if not started:
        record("sampling at Ts", False, f"start refused: {reply}")
        return
    # answer every state for ~100 samples with an action 10x beyond the limit: sampling, clipping
    msg = wire.next_state(int(reply.get("k", -1)))
    t_first = time.monotonic()
    clipped_ok, flags_ok, n = True, True, 0
    over = 10 * u_high
    while msg is not None and n < 100:
        wire.pub.put(p.encode_action(msg.k, over, version=version, instance=wire.instance))
        nxt = wire.next_state(msg.k)
        if nxt is None:
            break
        if n > 2:  # the first answers may meet a held action
            if version >= 2 and (nxt.applied is None or not np.allclose(nxt.applied, u_high)):
                clipped_ok = False
            if not nxt.flags & p.FLAG_ACTION_CLIPPED:
                flags_ok = False
        msg, n = nxt, n + 1
    running = wire.since(t_first)
    periods = np.diff([m.rig_time for m in running]) if len(running) > 2 else np.zeros(0)
    steps = np.diff([m.k for m in running]) if len(running) > 2 else np.zeros(0)
    mean = float(periods.mean()) if periods.size else float("nan")
    # the lab judges every transition so (backend/rigs/timing.py): k up by one, one period ± half of one
    one_period = float(np.mean(np.abs(periods - ts) <= PERIOD_TOLERANCE * ts)) if periods.size else 0.0
    record(
        "sampling at Ts",
        n >= 100 and abs(mean - ts) <= 0.1 * ts and one_period >= 0.95 and bool(np.all(steps == 1)),
        f"{n} states answered, rig-time period {1000 * mean:.2f} ms (Ts {1000 * ts:g} ms), "
        f"{100 * one_period:.0f}% of periods within ±{PERIOD_TOLERANCE:g} Ts, k up by one each: {bool(np.all(steps == 1))}",
    )
    record(
        "clipping",
        clipped_ok and flags_ok,
        ("applied " if version >= 2 else "")
        + f"{'=' if clipped_ok else '≠'} the limit {u_high.tolist()} for {over.tolist()}; flag 1 {'set' if flags_ok else 'missing'}",
    )

    # a late action: the answer to a state sent only once the rig has sampled the next one
    _, before = wire.control("status")
    assert msg is not None
    answered = wire.next_state(wire.latest_k())
    if answered is not None and wire.next_state(answered.k) is not None:
        wire.pub.put(p.encode_action(answered.k, 0.5 * u_high, version=version, instance=wire.instance))
    time.sleep(3 * ts)
    _, after = wire.control("status")
    late = int(after.get("missed", 0)) - int(before.get("missed", 0))
    record(
        "late actions counted",
        late >= 1,
        f"{late} more in the control reply's missed after one action sent after its state's successor",
    )

    # malformed actions: ignored and counted, the last valid action held
    _, before = wire.control("status")
    assert msg is not None
    good = 0.5 * u_high
    wire.pub.put(p.encode_action(msg.k, good, version=version, instance=wire.instance))
    bad = [
        b"\x07\x00garbage",  # an unknown version, too short
        p.encode_action(
            msg.k, np.full(spec.action_dim + 1, 0.1), version=version, instance=wire.instance
        ),  # wrong size
        p.encode_action(
            msg.k, np.full(spec.action_dim, np.nan), version=version, instance=wire.instance
        ),  # NaN
        p.encode_action(msg.k, good, version=version, instance=wire.instance)[:-1],  # truncated
    ]
    for blob in bad:
        wire.pub.put(blob)
    time.sleep(3 * ts)
    cur = wire.next_state(wire.latest_k())
    wire.pub.put(p.encode_action(cur.k if cur else 0, good, version=version, instance=wire.instance))
    after_state = wire.next_state(cur.k if cur else 0)
    _, after = wire.control("status")
    counted = int(after.get("malformed", 0)) - int(before.get("malformed", 0))
    held = after_state is not None and (
        version < 2 or (after_state.applied is not None and np.allclose(after_state.applied, good))
    )
    record(
        "malformed actions ignored",
        counted >= len(bad)
        and held
        and after_state is not None
        and bool(after_state.flags & p.FLAG_TRIAL_RUNNING),
        f"{counted} of {len(bad)} counted, the valid action held: {held}",
    )

    # watchdog: go quiet while running
    t_quiet = time.monotonic()
    time.sleep(min(watchdog + 5, 2.0 / ts) * ts)  # a watchdog longer than 2 s fails
    quiet = wire.since(t_quiet)
    fired = next((i for i, m in enumerate(quiet) if m.flags & p.FLAG_WATCHDOG), None)
    safe_after = fired is not None and all(m.flags & p.FLAG_SAFE for m in quiet[fired:])
    zero = fired is not None and (
        version < 2 or all(m.applied is not None and not np.any(m.applied) for m in quiet[fired:])
    )
    # it fires neither late nor early: a watchdog that fires before the samples its info declares cuts
    # trials the lab plans by that number (two samples of slack: the first quiet state may be under way)
    on_time = fired is not None and watchdog - 2 <= fired <= watchdog + 3
    record(
        "watchdog",
        on_time and safe_after and zero,
        f"flags 4|64 after {fired} quiet samples (watchdog {watchdog}"
        + ("" if fired is None or fired >= watchdog - 2 else ": it fires earlier than it declares")
        + f"); safe and zero after: {safe_after and zero}"
        + (
            ""
            if zero
            else " (the state first carrying flag 64 ends a period under the safe action: it reports "
            "zeros as applied; docs/rig-protocol.md, Timing)"
        ),
    )

    # the emergency-stop latch (protocol 2)
    if version < 2:
        record("stop latch", True, "protocol 1: no latch (a protocol 2 rig must have one)")
        return
    wire.control("arm")
    wire.control("start")
    ok_e, _ = wire.control("estop")
    latched_state = wire.next_state(wire.latest_k())
    refused_start, why = wire.control("start")
    refused_prepare, _ = wire.control("prepare")
    wire.pub.put(p.encode_action(wire.latest_k(), 0.5 * u_high, version=version, instance=wire.instance))
    moved = wire.next_state(wire.latest_k())
    still = moved is not None and moved.applied is not None and not np.any(moved.applied)
    ok_arm, _ = wire.control("arm")
    ok_start, _ = wire.control("start")
    record(
        "stop latch",
        ok_e
        and latched_state is not None
        and bool(latched_state.flags & p.FLAG_LATCHED)
        and not refused_start
        and not refused_prepare
        and still
        and ok_arm
        and ok_start,
        f"estop → flag 256 {'set' if latched_state is not None and latched_state.flags & p.FLAG_LATCHED else 'missing'}; start {'refused' if not refused_start else 'ACCEPTED'} ({str(why)[:60]}); actions ignored: {still}; arm then start: {ok_arm and ok_start}",
    )
    _instance_binding(wire, spec, version, record)


def _instance_binding(
    wire: _Wire, spec: plants.PlantSpec, version: int, record: Callable[[str, bool, str], bool]
) -> None:
    """Protocol 3: the rig's states carry its instance, and it acts on no action or command for another
    (the rig is running, after the stop latch's arm and start)."""
    if version < 3:
        record("instance binding", True, f"protocol {version}: none (a protocol 3 rig must bind)")
        return
    other = wire.instance ^ 0x5A5A5A5A5A5A5A5A
    bound = wire.instance
    start = wire.latest_k()
    wire.instance = other
    refused, _ = wire.control("start")
    wire.pub.put(p.encode_action(wire.latest_k(), 0.5 * spec.action_high, version=version, instance=other))
    after = wire.next_state(wire.latest_k())
    wire.instance = bound
    states = [m for m in wire.since(0) if m.k > start]
    own = bool(states) and all(m.instance == bound for m in states)
    ignored = (
        after is not None
        and after.applied is not None
        and not np.allclose(after.applied, 0.5 * spec.action_high)
    )
    record(
        "instance binding",
        own and not refused and ignored,
        f"states carry instance {p.instance_hex(bound)}: {own}; a start for another instance "
        f"{'refused' if not refused else 'ACCEPTED'}; its action ignored: {ignored}",
    )


def format_table(results: list[Result]) -> str:
    width = max(len(r.name) for r in results)
    lines = [f"{'obligation':<{width}}  result  detail", f"{'-' * width}  ------  ------"]
    lines += [f"{r.name:<{width}}  {'pass' if r.passed else 'FAIL':<6}  {r.detail}" for r in results]
    passed = sum(r.passed for r in results)
    lines.append(f"{passed} passed, {len(results) - passed} failed")
    return "\n".join(lines)


def check_login(endpoints: list[str], rig_id: str, prefix: str) -> Result:
    """A link without a login must get nothing through: the router refuses it (docs/rig-protocol.md,
    Credentials). One it accepts fails the check, and the detail says whether the rig even answers it."""
    import json

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("scouting/multicast/enabled", "false")
    try:
        anonymous = zenoh.open(conf)
    except Exception:  # zenoh's ZError: the router refused the link
        return Result("credentials", True, "the router refuses a link without a login")
    try:
        answers = rig_instances(anonymous, p.keys(rig_id, prefix)["info"], 1.0)
    finally:
        anonymous.close()
    return Result(
        "credentials",
        False,
        "the router ACCEPTS a link without a login"
        + (
            " and the rig answers it: anyone who reaches the endpoint can command the rig"
            if answers
            else " (the rig does not answer it)"
        ),
    )
