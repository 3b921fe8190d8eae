"""A rig's ``info`` reply checked against the plant it claims to be: what the lab, ``erlab rig check`` and
docs/rig-protocol.md agree a rig must say before a session may run on it."""

from __future__ import annotations

from typing import Any

import plants
from backend.rigs import protocol as p

REQUIRED = ("protocol", "rig", "plant", "state_dim", "action_dim", "ts", "watchdog", "can_teleport", "spec")
MAX_WATCHDOG_SECONDS = 1.0
"""The longest a rig's watchdog may let it run on the lab's last action without a new one: a watchdog of
``watchdog`` samples lasts ``watchdog · Ts`` seconds, and must be 1 sample or more and at most this."""


def info_problem(rig_id: str, info: dict[str, Any], *, check_version: bool = True) -> str | None:
    """Why this ``info`` does not describe a rig the lab may run sessions on, or None."""
    # another version may have other fields: its version is what to say first
    if check_version and info.get("protocol") not in p.SUPPORTED_VERSIONS:
        return (
            f"it speaks protocol version {info.get('protocol')}, this lab speaks {list(p.SUPPORTED_VERSIONS)}"
        )
    missing = [f for f in REQUIRED if f not in info]
    if missing:
        return f"its info lacks {missing}"
    if info["rig"] != rig_id:
        return f"its info names it {info['rig']!r}, not its id {rig_id!r}"
    if info["plant"] not in plants.names():
        return f"unknown plant {info['plant']!r}"
    spec = plants.spec(str(info["plant"]))
    if spec.reward_source != "quadratic":
        # the rig's word on its state is the truth, and the lab computes the reward from it: a reward that
        # only a simulator's code knows cannot be trusted from a rig
        return f"the {spec.name} takes its reward from its environment; a rig's plant needs the lab's quadratic reward"
    if (info["state_dim"], info["action_dim"]) != (spec.state_dim, spec.action_dim):
        return f"sizes {info['state_dim']}/{info['action_dim']}, the {spec.name} has {spec.state_dim}/{spec.action_dim}"
    ts = info["ts"]
    if not isinstance(ts, int | float) or isinstance(ts, bool) or abs(float(ts) - spec.ts) > 1e-9:
        return f"ts {ts!r} s, the {spec.name}'s is {spec.ts} s"
    if not isinstance(info["spec"], dict) or "name" not in info["spec"]:
        return "its spec is not the plant's spec object"
    watchdog = info["watchdog"]
    if not isinstance(watchdog, int) or isinstance(watchdog, bool) or watchdog < 1:
        return f"watchdog {watchdog!r}: a rig without a working watchdog (≥ 1 sample) is not offered for sessions"
    if watchdog * spec.ts > MAX_WATCHDOG_SECONDS + 1e-9:
        return (
            f"watchdog {watchdog} samples = {watchdog * spec.ts:g} s, longer than the {MAX_WATCHDOG_SECONDS:g} s "
            "a rig may run on without the lab"
        )
    if info["protocol"] >= 3 and p.parse_instance(info.get("instance")) is None:
        return (
            f"instance {info.get('instance')!r}: protocol 3 names a rig's instance by 16 lowercase hex digits"
        )
    if not isinstance(info["can_teleport"], bool):
        return f"can_teleport {info['can_teleport']!r} is not true or false"
    return None
