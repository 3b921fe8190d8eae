"""The 3D view behind the lab's token: viser listens on loopback only, and the browser reaches it through
the lab — its page at ``/api/viewer/ui/`` (the token middleware guards it like every route) and its
WebSocket at ``/api/viewer/ui`` (token and Origin checked here, then every frame relayed both ways).
viser itself has no authentication: its port refuses whatever does not carry the secret this relay adds
(backend/services/viewer/_gate.py), so no other process of the host reaches it either."""

from __future__ import annotations

import asyncio
import contextlib

import httpx
import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool
from websockets.asyncio.client import connect

from backend.api.deps import LabDep
from backend.api.errors import not_found
from backend.api.routes.stream import same_origin
from backend.api.security import presented_token, token_ok
from backend.services.viewer import SECRET_HEADER, VIEWER_HEADER, VIEWER_KEY
from backend.state import LabState

router = APIRouter(tags=["viewer"])
PREFIX = "/viewer/ui"


async def _upstream(lab: LabState) -> int:
    info = await run_in_threadpool(lab.viewer.info)  # starts viser on first use
    return int(info["port"])


@router.get(PREFIX + "/{path:path}", include_in_schema=False)
async def viewer_page(path: str, lab: LabDep, request: Request) -> Response:
    if any(ord(c) < 0x20 or ord(c) == 0x7F for c in path):
        not_found("no such file of the 3D view")  # a control character is in no file's name
    # a viewer's own view, /v/<key>/…: the same page (it opens its socket at /v/<key>, relayed as that view)
    parts = path.split("/", 2)
    if len(parts) >= 2 and parts[0] == "v" and VIEWER_KEY.fullmatch(parts[1]):
        path = parts[2] if len(parts) == 3 else ""
    port = await _upstream(lab)
    try:
        async with httpx.AsyncClient(timeout=30) as client:
            r = await client.get(
                f"http://127.0.0.1:{port}/{path}",
                params=request.query_params,
                headers={SECRET_HEADER: lab.viewer.secret},
            )
    except httpx.HTTPError as exc:
        raise HTTPException(
            status_code=502, detail=f"the 3D view did not answer: {type(exc).__name__}"
        ) from None
    keep = {k: v for k, v in r.headers.items() if k.lower() in ("content-type", "cache-control", "etag")}
    return Response(r.content, status_code=r.status_code, headers=keep)


@router.websocket(PREFIX)
async def viewer_socket(ws: WebSocket) -> None:
    await _relay(ws, "")


@router.websocket(PREFIX + "/v/{key}")
async def own_viewer_socket(ws: WebSocket, key: str) -> None:
    """A viewer's own view: viser is told the key with the connection (``VIEWER_HEADER``)."""
    if not VIEWER_KEY.fullmatch(key):
        await ws.accept()
        await ws.close(code=4404, reason="a viewer's key is 8–64 letters, digits, - or _")
        return
    await _relay(ws, key)


async def _relay(ws: WebSocket, key: str) -> None:
    lab: LabState = ws.app.state.lab
    if not token_ok(presented_token(ws.headers, ws.cookies, ws.query_params), lab.token) or not same_origin(
        ws
    ):
        await ws.accept()
        await ws.close(code=4401, reason="the 3D view needs the lab's token")
        return
    port = await _upstream(lab)
    protocols = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=protocols or None,  # type: ignore[arg-type]
            max_size=None,
            additional_headers={SECRET_HEADER: lab.viewer.secret, VIEWER_HEADER: key},
        )
    except (OSError, websockets.WebSocketException):
        await ws.accept()
        await ws.close(code=1011, reason="the 3D view is not running")
        return
    await ws.accept(subprotocol=upstream.subprotocol)

    async def browser_to_viser() -> None:
        while True:
            message = await ws.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))

    async def viser_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    tasks = [asyncio.ensure_future(browser_to_viser()), asyncio.ensure_future(viser_to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await upstream.close()
        with contextlib.suppress(Exception):
            await ws.close()
