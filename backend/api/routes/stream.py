"""Live deltas over WebSocket: status changes, trajectory summaries and evaluation points, each once and in
order. A client that reconnects passes ``?since=<last l it has>`` and gets only what is new."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.concurrency import run_in_threadpool

from backend.api.security import presented_token, token_ok
from backend.state import LabState
from storage import NotFoundError

router = APIRouter(tags=["stream"])


async def _authorized(ws: WebSocket) -> LabState | None:
    lab: LabState = ws.app.state.lab
    if not token_ok(presented_token(ws.headers, ws.cookies, ws.query_params), lab.token):
        # accept, then close with a code a browser can read (a refused handshake is an anonymous 403)
        await ws.accept()
        await ws.close(code=4401, reason="missing or wrong token")
        return None
    return lab


async def _pump(ws: WebSocket, queue: asyncio.Queue[dict[str, Any]], sent: dict[int, int]) -> None:
    """Forward live messages, dropping evaluation points already sent from history."""
    while True:
        message = await queue.get()
        if message.get("type") == "evaluation":
            sid = int(message["session"])
            if message["trajectory"] <= sent.get(sid, -1):
                continue
            sent[sid] = message["trajectory"]
        await ws.send_json(message)


@router.websocket("/sessions/{session_id}/stream")
async def session_stream(ws: WebSocket, session_id: int, since: int = -1) -> None:
    lab = await _authorized(ws)
    if lab is None:
        return
    topic = f"session:{session_id}"
    queue = lab.hub.subscribe(topic)  # subscribe before reading history: nothing falls in between
    try:
        try:
            rec = await run_in_threadpool(lab.repo.get_session, session_id)
        except NotFoundError as exc:
            await ws.accept()
            await ws.close(code=4404, reason=str(exc))
            return
        await ws.accept()
        history = await run_in_threadpool(lab.repo.curve, session_id, since)
        await ws.send_json(
            {"type": "hello", "session": session_id, "status": rec.status, "trajectories": rec.trajectories}
        )
        sent: dict[int, int] = {session_id: since}
        for point in history:
            await ws.send_json({"type": "evaluation", "session": session_id, **point})
            sent[session_id] = point["trajectory"]
        await _pump(ws, queue, sent)
    except WebSocketDisconnect:
        pass
    finally:
        lab.hub.unsubscribe(topic, queue)


@router.websocket("/experiments/{experiment_id}/stream")
async def experiment_stream(ws: WebSocket, experiment_id: int) -> None:
    lab = await _authorized(ws)
    if lab is None:
        return
    topic = f"experiment:{experiment_id}"
    queue = lab.hub.subscribe(topic)
    try:
        try:
            await run_in_threadpool(lab.repo.get_experiment, experiment_id)
        except NotFoundError as exc:
            await ws.accept()
            await ws.close(code=4404, reason=str(exc))
            return
        await ws.accept()
        sessions = await run_in_threadpool(
            lambda: lab.repo.list_sessions(experiment_id=experiment_id, limit=10_000)
        )
        await ws.send_json(
            {
                "type": "hello",
                "experiment": experiment_id,
                "sessions": [{"id": s.id, "status": s.status} for s in sessions],
            }
        )
        sent: dict[int, int] = {}
        for s in sessions:
            for point in await run_in_threadpool(lab.repo.curve, s.id):
                await ws.send_json({"type": "evaluation", "session": s.id, **point})
                sent[s.id] = point["trajectory"]
        await _pump(ws, queue, sent)
    except WebSocketDisconnect:
        pass
    finally:
        lab.hub.unsubscribe(topic, queue)
