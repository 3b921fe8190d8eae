"""Who answers for a rig id: every ``info`` reply, unconsolidated, and how many distinct rigs they come from
(by their instance, else their Zenoh session). The directory, a session's rig and ``erlab rig check`` ask."""

from __future__ import annotations

from typing import Any

import zenoh

from backend.rigs import protocol as p


def rig_instances(session: zenoh.Session, key: str, timeout: float) -> list[dict[str, Any]]:
    """Every ``info`` reply for one rig id, unconsolidated: more than one means two rigs share the id."""
    return collect_instances(ask_instances(session, key, timeout))


def ask_instances(session: zenoh.Session, key: str, timeout: float) -> Any:
    """Send an unconsolidated ``info`` query; its replies are read with ``collect_instances`` (many queries
    can be in flight at once)."""
    return session.get(
        key, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout
    )


def collect_instances(replies: Any) -> list[dict[str, Any]]:
    answers: list[dict[str, Any]] = []
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            answer = p.decode_json(reply.ok.payload.to_bytes())
        except p.ProtocolError:
            answer = None
        if isinstance(answer, dict):
            replier = reply.replier_id
            answer["_replier"] = str(replier.zid) if replier is not None else str(len(answers))
            answers.append(answer)
    return answers


def distinct(answers: list[dict[str, Any]]) -> int:
    """How many rigs the replies come from (by their instance, else their Zenoh session)."""
    return len({a.get("instance") or a["_replier"] for a in answers})
