"""Live deltas over WebSocket: status changes, trajectory summaries and evaluation points, each once and in
order. A client that reconnects passes ``?since=<last l it has>`` and gets only what is new."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.concurrency import run_in_threadpool

from backend.api.deps import MAX_INT
from backend.api.security import presented_token, token_ok
from backend.state import LabState
from storage import NotFoundError

router = APIRouter(tags=["stream"])


def same_origin(ws: WebSocket) -> bool:
    """A browser always sends Origin: it must be this server (the Host it asked for). A page elsewhere
    could otherwise ride on the cookie (SameSite protects only same-site). Scripts send no Origin."""
    origin = ws.headers.get("origin")
    if origin is None:
        return True
    parsed = urlsplit(origin)
    return parsed.scheme in ("http", "https") and parsed.netloc == ws.headers.get("host", "")


async def _authorized(ws: WebSocket, object_id: int) -> LabState | None:
    lab = await _admitted(ws)
    if lab is None:
        return None
    if not 1 <= object_id <= MAX_INT:
        await ws.accept()
        await ws.close(code=4404, reason=f"no such id {object_id}")
        return None
    return lab


async def _admitted(ws: WebSocket) -> LabState | None:
    """The lab, for a client with its token on a page of this server; else the socket is closed."""
    lab: LabState = ws.app.state.lab
    # accept, then close with a code a browser can read (a refused handshake is an anonymous 403)
    if not token_ok(presented_token(ws.headers, ws.cookies, ws.query_params), lab.token):
        await ws.accept()
        await ws.close(code=4401, reason="missing or wrong token")
        return None
    if not same_origin(ws):
        await ws.accept()
        await ws.close(code=4403, reason="a stream is served to pages of this server only")
        return None
    return lab


async def _pump(ws: WebSocket, queue: asyncio.Queue[dict[str, Any]], sent: dict[int, int]) -> None:
    """Forward live messages, dropping evaluation points already sent from history, until the client goes."""

    async def send() -> None:
        while True:
            message = await queue.get()
            if message.get("type") == "evaluation":
                sid = int(message["session"])
                if message["l"] <= sent.get(sid, -1):
                    continue
                sent[sid] = message["l"]
            await ws.send_json(message)

    await _until_gone(ws, send)


async def _until_gone(ws: WebSocket, send: Callable[[], Awaitable[None]]) -> None:
    """Run ``send`` until the client goes: a receiver runs beside the sender, so a client that disconnects
    ends the task at once instead of leaving it parked on a queue that may never get another message."""

    async def receive() -> None:
        while (await ws.receive())["type"] != "websocket.disconnect":
            pass  # the client has nothing to say; anything it sends is ignored

    tasks = [asyncio.ensure_future(send()), asyncio.ensure_future(receive())]
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if (
                not task.cancelled()
                and task.exception() is not None
                and not isinstance(task.exception(), WebSocketDisconnect | RuntimeError)
            ):
                raise task.exception()  # type: ignore[misc]
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


@router.websocket("/sessions/{session_id}/stream")
async def session_stream(ws: WebSocket, session_id: int, since: int = -1) -> None:
    lab = await _authorized(ws, session_id)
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
        history = await run_in_threadpool(lab.repo.curve, session_id, max(-1, min(since, MAX_INT)))
        await ws.send_json(
            {"type": "hello", "session": session_id, "status": rec.status, "trajectories": rec.trajectories}
        )
        sent: dict[int, int] = {session_id: max(-1, min(since, MAX_INT))}
        for point in history:
            await ws.send_json({"type": "evaluation", "session": session_id, **point})
            sent[session_id] = point["l"]
        await _pump(ws, queue, sent)
    except WebSocketDisconnect:
        pass
    finally:
        lab.hub.unsubscribe(topic, queue)


@router.websocket("/experiments/{experiment_id}/stream")
async def experiment_stream(ws: WebSocket, experiment_id: int) -> None:
    lab = await _authorized(ws, experiment_id)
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
                sent[s.id] = point["l"]
        await _pump(ws, queue, sent)
    except WebSocketDisconnect:
        pass
    finally:
        lab.hub.unsubscribe(topic, queue)


TABLE_TICK = 0.5
"""The run table's stream sends at most one message of changes a tick (those within one go as one), and
looks for created or deleted sessions at least once a tick."""


@router.websocket("/sessions/stream")
async def sessions_stream(ws: WebSocket) -> None:
    """The run table's live updates: ``{"type": "changed", "ids": [...]}`` for sessions whose row changed
    (status, a trajectory, an evaluation, a bulk action), at most one message every ``TABLE_TICK``, and
    ``{"type": "membership", "newest": id, "count": n}`` when sessions were created or deleted (by any
    path: the API, the CLI, an experiment or a sweep), so a page re-reads only what it shows."""
    lab = await _admitted(ws)
    if lab is None:
        return
    queue = lab.hub.subscribe("sessions")
    try:
        await ws.accept()
        membership = lab.repo.session_membership()
        await ws.send_json({"type": "membership", "newest": membership[0], "count": membership[1]})

        async def send() -> None:
            nonlocal membership
            loop = asyncio.get_running_loop()
            sent_at = -TABLE_TICK
            while True:
                # a change goes out at once after a quiet spell, then at most one message a tick
                changed: set[int] = set()
                with contextlib.suppress(TimeoutError):
                    changed.update((await asyncio.wait_for(queue.get(), TABLE_TICK)).get("ids", ()))
                if changed and (wait := sent_at + TABLE_TICK - loop.time()) > 0:
                    await asyncio.sleep(wait)
                while not queue.empty():
                    changed.update(queue.get_nowait().get("ids", ()))
                if changed:
                    await ws.send_json({"type": "changed", "ids": sorted(changed)})
                    sent_at = loop.time()
                now = lab.repo.session_membership()  # two indexed aggregates: cheap on the loop
                if now != membership:
                    membership = now
                    await ws.send_json({"type": "membership", "newest": now[0], "count": now[1]})

        await _until_gone(ws, send)
    except WebSocketDisconnect:
        pass
    finally:
        lab.hub.unsubscribe("sessions", queue)
