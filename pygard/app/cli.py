"""``gard app``: start the therapist console and patient games.

    gard app                                   # the emulated device, the mouse as the patient's hand
    gard app --interface socketcan --channel can0   # a real GARD controller
    gard app --data DIR [--db postgresql://host/gard]  # the store its trials are kept in

It prints the console's and the patient screen's addresses (with their
tokens) and serves until Ctrl-C; stopping halts a running mode, ends the
trial and the session being recorded.
"""
from __future__ import annotations

import ipaddress
import os
import socket
import threading
from typing import Optional

from ..errors import GardInvalidArgument
from ..store.cli import location, store_options


def add_parser(sub) -> None:
    a = sub.add_parser("app", help="the therapist console and patient games, a local web application")
    a.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    a.add_argument("--port", type=int, default=8765)
    a.add_argument("--interface", default=None,
                   help="python-can interface of a real device (socketcan, pcan, ...); default: the emulated device")
    a.add_argument("--channel", default="can0")
    a.add_argument("--bitrate", type=int, default=1_000_000)
    a.add_argument("--token", default=os.environ.get("GARD_APP_TOKEN"),
                   help="the therapist's token (default: a random one, printed; or $GARD_APP_TOKEN)")
    store_options(a)
    a.add_argument("--patient", default=None, help="the store's patient id (P-...) to start with")
    a.add_argument("--speed", type=float, default=1.0,
                   help="emulated device only: device seconds per wall second (1 = real time)")
    a.set_defaults(func=main)


def _check(host: str, port: int, speed: float, token: Optional[str], patient: Optional[str] = None) -> None:
    if not 0 < port < 65536:
        raise GardInvalidArgument(f"--port {port}: 1..65535")
    if not 0.1 <= speed <= 10:
        raise GardInvalidArgument(f"--speed {speed}: 0.1..10")
    if token is not None and len(token) < 8:
        raise GardInvalidArgument("--token: at least 8 characters")
    if patient is not None:
        from ..store import ids

        ids.normalize(patient, "P")
    try:
        socket.getaddrinfo(host, port)
    except socket.gaierror as e:
        raise GardInvalidArgument(f"--host {host!r}: {e}") from None


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def build(interface: Optional[str] = None, channel: str = "can0", bitrate: int = 1_000_000, speed: float = 1.0,
          token: Optional[str] = None, data=None, db: Optional[str] = None, patient: Optional[str] = None):
    """(ASGI app, service, access) on a new device link, recording in the
    store in ``data`` (default: the user's data folder) or on ``db``."""
    from .link import DeviceLink
    from .records import Records
    from .server import Access, create_app
    from .service import AppService

    records = Records.open(data, db, device_label=f"{interface}:{channel}" if interface else "emulator")
    try:
        if patient is not None and records.available:
            records.store.patient(patient)   # a patient the store does not have: refused before anything starts
        link = DeviceLink.connect(interface, channel, bitrate) if interface else DeviceLink.emulated_device(speed)
    except BaseException:
        records.close()
        raise
    access = Access(therapist=token) if token else Access()
    service = AppService(link, records, patient)
    return create_app(service, access), service, access


def main(a) -> int:
    import uvicorn

    _check(a.host, a.port, a.speed, a.token, a.patient)
    data, db = location(a)
    app, service, access = build(a.interface, a.channel, a.bitrate, a.speed, a.token, data, db, a.patient)
    where = f"http://{a.host if ':' not in a.host else '[' + a.host + ']'}:{a.port}"
    device = f"{a.interface} {a.channel}" if a.interface else f"the emulated device ({a.speed:g}x real time)"
    print(f"gard app on {device}", flush=True)
    rec = service.records
    print(f"  trials kept in:    {rec.store.where}" if rec.available else f"  NOT RECORDING:     {rec.problem}",
          flush=True)
    print(f"  therapist console: {where}/console?token={access.therapist}", flush=True)
    print(f"  patient screen:    {where}/patient?token={access.patient}", flush=True)
    if not is_loopback(a.host):
        print(f"  listening on {a.host}: anyone who can reach it needs a token; keep the console's private",
              flush=True)
    uvicorn.run(app, host=a.host, port=a.port, log_level="warning", ws_max_size=1 << 20)
    return 0


class ServerThread:
    """The app served from a background thread on an ephemeral port (tests, bench)."""

    def __init__(self, app, host: str = "127.0.0.1"):
        import uvicorn

        sock = socket.socket()
        sock.bind((host, 0))
        self.port = sock.getsockname()[1]
        sock.close()
        self.url = f"http://{host}:{self.port}"
        cfg = uvicorn.Config(app, host=host, port=self.port, log_level="warning", ws_max_size=1 << 20)
        self.server = uvicorn.Server(cfg)
        self.thread = threading.Thread(target=self.server.run, name="gard-app", daemon=True)

    def __enter__(self):
        self.thread.start()
        import time

        t0 = time.monotonic()
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() - t0 > 60:
                raise RuntimeError("gard app did not start")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=15)
