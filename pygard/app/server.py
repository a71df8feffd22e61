"""The web side of ``gard app``: a Starlette application on uvicorn.

Routes (small and composable, as Starlette's own): the pages (``/console``
for the therapist, ``/patient`` for the patient's screen), their static files,
a WebSocket ``/ws`` that streams every telemetry set and takes commands, a
few HTTP endpoints for images (the map and the ROM preview as PNG, a PNG
map upload), and the records a therapist downloads (the therapist's token
only): a session's and a patient's progress report as HTML or PDF, and a
patient's export (ZIP).

Access: every page and call carries a token (``?token=``). The therapist's
token may do everything; the patient's token only opens the patient screen,
whose commands the service checks (:data:`service.PATIENT_COMMANDS`). Both
are printed at start. A WebSocket from another origin (a web page elsewhere
that tries to reach the local server) is refused.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, RedirectResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from ..errors import GardError, GardInvalidArgument, GardStateError
from .service import AppService, Client, CommandError

STATIC = Path(__file__).resolve().parent / "static"
ROLES = ("therapist", "patient")
MAX_MESSAGE_BYTES = 256 * 1024


@dataclass
class Access:
    """The two tokens and what each may open."""

    therapist: str = field(default_factory=lambda: secrets.token_urlsafe(12))
    patient: str = field(default_factory=lambda: secrets.token_urlsafe(12))

    def role_of(self, token: Optional[str]) -> Optional[str]:
        if not token:
            return None
        if secrets.compare_digest(token, self.therapist):
            return "therapist"
        if secrets.compare_digest(token, self.patient):
            return "patient"
        return None

    def allows(self, token: Optional[str], role: str) -> bool:
        have = self.role_of(token)
        return have == "therapist" or (have == "patient" and role == "patient")


def _same_origin(ws: WebSocket) -> bool:
    origin = ws.headers.get("origin")
    if origin is None:           # not a browser (a script, the bench): the token decides
        return True
    return urlsplit(origin).netloc == ws.headers.get("host")


def create_app(service: AppService, access: Access) -> Starlette:
    def token_of(request) -> Optional[str]:
        return request.query_params.get("token")

    def require(request, role: str) -> Optional[Response]:
        if not access.allows(token_of(request), role):
            return PlainTextResponse(f"403: this needs the {role}'s token (printed when gard app started)",
                                     status_code=403)
        return None

    async def console(request):
        return require(request, "therapist") or FileResponse(STATIC / "console.html")

    async def patient(request):
        return require(request, "patient") or FileResponse(STATIC / "patient.html")

    async def index(request):
        t = token_of(request)
        role = access.role_of(t)
        if role is None:
            return PlainTextResponse("gard app: open the console or patient link printed at start "
                                     "(they carry the token)", status_code=403)
        return RedirectResponse(f"/{'console' if role == 'therapist' else 'patient'}?token={t}")

    async def map_png(request):
        return require(request, "patient") or Response(service.map_png, media_type="image/png",
                                                       headers={"Cache-Control": "no-store"})

    async def rom_png(request):
        if (denied := require(request, "therapist")) is not None:
            return denied
        if not service.rom_png:
            return PlainTextResponse("no ROM preview yet", status_code=404)
        return Response(service.rom_png, media_type="image/png", headers={"Cache-Control": "no-store"})

    async def upload_png(request):
        if (denied := require(request, "therapist")) is not None:
            return denied
        q = request.query_params
        try:
            res = float(q.get("res_mm", "1"))
            origin = (float(q.get("x0_mm", "0")), float(q.get("y0_mm", "0")))
        except ValueError:
            return JSONResponse({"ok": False, "error": "res_mm, x0_mm, y0_mm must be numbers"}, status_code=400)
        body = await request.body()
        try:
            r = await service.load_png(body, res, origin, q.get("invert") == "1")
        except (GardError, ValueError) as e:
            return JSONResponse({"ok": False, "error": str(e)}, status_code=400)
        return JSONResponse({"ok": True, "result": r})

    async def records_error(e: GardError) -> Response:
        code = 400 if isinstance(e, GardInvalidArgument) else 503 if isinstance(e, GardStateError) else 500
        return PlainTextResponse(f"{code}: {e}", status_code=code)

    async def report(request):
        """/api/records/session/S-....html|pdf, /api/records/progress/P-....html|pdf"""
        if (denied := require(request, "therapist")) is not None:
            return denied
        kind, key, fmt = request.path_params["kind"], request.path_params["key"], request.path_params["fmt"]
        try:
            data = await service.records.report(kind, key, fmt)
        except GardError as e:
            return await records_error(e)
        if fmt == "html":   # one self-contained page: nothing to load, nothing to run
            return Response(data, media_type="text/html; charset=utf-8",
                            headers={"Cache-Control": "no-store", "Content-Security-Policy":
                                     "default-src 'none'; img-src data:; style-src 'unsafe-inline'"})
        return Response(data, media_type="application/pdf", headers={
            "Cache-Control": "no-store", "Content-Disposition": f'attachment; filename="{kind}-{_safe_name(key)}.pdf"'})

    async def export(request):
        """/api/records/export/P-....zip: everything held about the patient."""
        if (denied := require(request, "therapist")) is not None:
            return denied
        try:
            pid, data, problems = await service.records.export(request.path_params["key"])
        except GardError as e:
            return await records_error(e)
        for p in problems:
            service.note(f"export {pid}: {p}")
        return Response(data, media_type="application/zip", headers={
            "Cache-Control": "no-store", "Content-Disposition": f'attachment; filename="{pid}.zip"'})

    async def status(request):
        if (denied := require(request, "patient")) is not None:
            return denied
        return Response(service.status_message(), media_type="application/json")

    async def ws_endpoint(ws: WebSocket):
        role = ws.query_params.get("role", "patient")
        if role not in ROLES or not access.allows(ws.query_params.get("token"), role) or not _same_origin(ws):
            await ws.close(code=1008)   # policy violation: no token for this role, or a foreign page
            return
        await ws.accept()
        client = Client(role, ws.send_text, on_sent=service.telemetry_sent)
        service.add_client(client)
        pump = asyncio.create_task(client.pump())
        tasks: set = set()
        try:
            while True:
                text = await ws.receive_text()
                if len(text) > MAX_MESSAGE_BYTES:
                    client.push(json.dumps({"type": "ack", "id": None, "ok": False,
                                            "error": f"message of {len(text)} bytes, at most {MAX_MESSAGE_BYTES}"}))
                    continue
                try:
                    msg = json.loads(text)
                    cmd, mid, args = msg["cmd"], msg.get("id"), msg.get("args") or {}
                    if not isinstance(cmd, str):
                        raise TypeError
                except (ValueError, KeyError, TypeError):
                    client.push(json.dumps({"type": "ack", "id": None, "ok": False,
                                            "error": 'messages are JSON {"cmd": ..., "id": ..., "args": {...}}'}))
                    continue
                if mid is None:       # fire and forget (pointer moves, presence): in order, now
                    with contextlib.suppress(CommandError, GardError, ValueError):
                        await service.handle(client, cmd, args)
                    continue
                t = asyncio.create_task(_command(service, client, cmd, mid, args))
                tasks.add(t)
                t.add_done_callback(tasks.discard)
        except WebSocketDisconnect:
            pass
        finally:
            pump.cancel()
            if service.link.hand is not None:  # the page is gone: nobody holds the pointer any more
                service.link.hand.release()
            service.remove_client(client)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        await service.start()
        try:
            yield
        finally:
            await service.stop()

    async def favicon(request):
        return Response(status_code=204)

    async def report_or_export(request):
        kind, fmt = request.path_params["kind"], request.path_params["fmt"]
        if kind == "export" and fmt == "zip":
            return await export(request)
        if kind in ("session", "progress") and fmt in ("html", "pdf"):
            return await report(request)
        return PlainTextResponse("404: /api/records/session/S-….html|pdf, /api/records/progress/P-….html|pdf, "
                                 "/api/records/export/P-….zip", status_code=404)

    routes = [Route("/", index), Route("/favicon.ico", favicon), Route("/console", console), Route("/patient", patient),
              Route("/api/map.png", map_png), Route("/api/rom.png", rom_png),
              Route("/api/map/png", upload_png, methods=["POST"]), Route("/api/status", status),
              Route("/api/records/{kind:str}/{key:str}.{fmt:str}", report_or_export),
              WebSocketRoute("/ws", ws_endpoint), Mount("/static", StaticFiles(directory=STATIC), name="static")]
    return Starlette(routes=routes, lifespan=lifespan)


def _safe_name(key: str) -> str:
    """An id for a file name: letters, digits and '-' only (ids are; anything else is dropped)."""
    return "".join(c for c in key if c.isalnum() or c == "-")[:24]


async def _command(service: AppService, client: Client, cmd: str, mid, args) -> None:
    try:
        result = await service.handle(client, cmd, args)
        reply = {"type": "ack", "id": mid, "ok": True, "result": result}
    except (CommandError, GardError, ValueError) as e:
        reply = {"type": "ack", "id": mid, "ok": False, "error": str(e) or type(e).__name__}
    client.push(json.dumps(reply, default=str))
