"""A trial's raw telemetry: one compressed file beside the database, named by
its SHA-256, appended second by second so that a crash loses at most the last
second.

Format: a gzip file of CSV text (``zcat`` reads it, so does any CSV tool) made
of several gzip members (RFC 1952 allows any number, each with its own CRC-32
and length): the first holds the header line of :data:`COLUMNS`, each later
one a chunk of rows. Floats are written in Python's shortest round-trip form,
so reading gives back the very doubles written.

Durability (the fsync policy): rows given to :meth:`TelemetryWriter.append`
are buffered until they span one second of telemetry time (100 rows at the
device's 100 Hz) or one second of wall time has passed since the last write;
then the chunk is written as one gzip member and the file is fsync'ed. A
killed writer therefore loses at most the last second; a chunk torn by the kill
fails its CRC and is cut off when the file is salvaged (:func:`salvage`).
While a trial records, its file is ``partial/<trial id>.csv.gz``, locked
(``flock``) by the writer, so that whoever salvages can tell a live recording
from a dead one; once ended it moves to ``<first 2 hex>/<sha256>.csv.gz``.
"""
from __future__ import annotations

import fcntl
import gzip
import hashlib
import io
import math
import os
import threading
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import GardInvalidArgument, GardIOError

RATE_HZ = 100.0  # the device's telemetry rate (TPDO sets, docs/device-od.md)
FLUSH_S = 1.0    # at most this much telemetry (and wall time) is buffered unwritten

# (name, unit): the telemetry a trial keeps, in file order
COLUMNS = (
    ("t_s", "s"),                       # device time of the sample
    ("x_mm", "mm"), ("y_mm", "mm"),     # handle position
    ("vx_mm_s", "mm/s"), ("vy_mm_s", "mm/s"),                # measured velocity
    ("fx_n", "N"), ("fy_n", "N"),       # in-plane hand force (load cell)
    ("target_vx_mm_s", "mm/s"), ("target_vy_mm_s", "mm/s"),  # desired velocity (motion source)
    ("state", ""), ("mode", ""), ("flags", ""),              # supervisor state, mode, GARD_FLAG_* bits
)
NAMES = tuple(c[0] for c in COLUMNS)
HEADER = ",".join(NAMES) + "\n"
SUFFIX = ".csv.gz"
PARTIAL = "partial"
# Telemetry objects (pygard.device.telemetry.Telemetry: the CANopen client's; pygard.sim.hil's
# adds its per-tick columns) are read by attribute: the column(s) each one fills.
_ATTRS = (("t_s", ("t_s",)), ("pos_mm", ("x_mm", "y_mm")), ("true_pos_mm", ("x_mm", "y_mm")),
          ("vel_mm_s", ("vx_mm_s", "vy_mm_s")), ("force_n", ("fx_n", "fy_n")),
          # the motion source's output (pygard.sim.hil's target_mm_s is what the drives got, after
          # feed-forward: not this column)
          ("desired_mm_s", ("target_vx_mm_s", "target_vy_mm_s")),
          ("state", ("state",)), ("mode", ("mode",)), ("flags", ("flags",)), ("motion_flags", ("flags",)))


def final_name(sha256: str) -> str:
    """Where a finished file lives, relative to the telemetry folder."""
    return f"{sha256[:2]}/{sha256}{SUFFIX}"


def partial_name(trial_id: str) -> str:
    return f"{PARTIAL}/{trial_id}{SUFFIX}"


def as_rows(data) -> np.ndarray:
    """Telemetry as an (n, len(COLUMNS)) float64 array: an array of that
    shape, a mapping of column names to arrays, or a telemetry object with
    ``t_s``, ``pos_mm`` (or ``true_pos_mm``), ``vel_mm_s``, ``force_n`` ...
    attributes. Columns not given are NaN; ``t_s`` and the position are
    required."""
    if isinstance(data, np.ndarray) or isinstance(data, (list, tuple)):
        a = np.asarray(data, dtype=np.float64)
        if a.ndim == 1 and a.size == 0:
            a = a.reshape(0, len(COLUMNS))
        if a.ndim != 2 or a.shape[1] != len(COLUMNS):
            raise GardInvalidArgument(f"telemetry rows must be (n, {len(COLUMNS)}) for columns {', '.join(NAMES)}; "
                                      f"got shape {a.shape}")
        return a
    cols: dict = {}
    if isinstance(data, dict):
        unknown = set(data) - set(NAMES)
        if unknown:
            raise GardInvalidArgument(f"unknown telemetry columns {sorted(unknown)}; known: {', '.join(NAMES)}")
        cols = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in data.items()}
    else:
        for attr, names in _ATTRS:
            v = getattr(data, attr, None)
            if v is None or names[0] in cols:
                continue
            v = np.asarray(v, dtype=np.float64)
            v = v.reshape(len(v), -1)
            for i, name in enumerate(names):
                if i < v.shape[1]:
                    cols[name] = v[:, i]
    for need in ("t_s", "x_mm", "y_mm"):
        if need not in cols:
            raise GardInvalidArgument(f"telemetry needs {need} (columns: {', '.join(NAMES)})")
    n = len(cols["t_s"])
    bad = {k: len(v) for k, v in cols.items() if len(v) != n}
    if bad:
        raise GardInvalidArgument(f"telemetry columns differ in length: t_s has {n} rows, {bad}")
    out = np.full((n, len(COLUMNS)), np.nan)
    for i, name in enumerate(NAMES):
        if name in cols:
            out[:, i] = cols[name]
    return out


def csv_rows(rows: np.ndarray) -> bytes:
    # repr: the shortest text that parses back to the same double
    return "".join(",".join(map(repr, r)) + "\n" for r in rows.tolist()).encode("ascii")


def _member(text: bytes) -> bytes:
    return gzip.compress(text, compresslevel=6, mtime=0)


@dataclass
class Finished:
    sha256: str
    rows: int
    bytes: int


class TelemetryWriter:
    """Appends one trial's telemetry to its partial file (see the module's
    fsync policy); :meth:`finish` closes it and gives its hash. Thread-safe:
    a telemetry thread may append while another ends the trial."""

    def __init__(self, folder: Path, trial_id: str, flush_s: float = FLUSH_S, rate_hz: float = RATE_HZ):
        self.folder = Path(folder)
        self.path = self.folder / partial_name(trial_id)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_s = flush_s
        self.rate_hz = rate_hz
        self._lock = threading.Lock()
        self._buf: list = []
        self._buf_rows = 0
        self._last_t = -math.inf
        self._last_write = time.monotonic()
        self.rows = 0  # rows accepted (written or buffered)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise GardIOError(f"{self.path}: another process is recording this trial") from None
        self._f = os.fdopen(fd, "ab")
        if self._f.tell() == 0:
            self._write(_member(HEADER.encode()))
            _fsync_dir(self.path.parent)

    def _write(self, member: bytes) -> None:
        self._f.write(member)
        self._f.flush()
        os.fsync(self._f.fileno())
        self._last_write = time.monotonic()

    def append(self, data) -> int:
        """Add rows (anything :func:`as_rows` takes); the rows accepted so far.
        Times must be finite and increase past the last row appended; a bad
        chunk raises GardInvalidArgument and nothing of it is kept."""
        rows = as_rows(data)
        with self._lock:
            if self._f is None:
                raise GardInvalidArgument(f"{self.path.name}: the trial has ended; no more telemetry")
            if len(rows) == 0:
                return self.rows
            t = rows[:, 0]
            if not np.all(np.isfinite(t)):
                raise GardInvalidArgument("telemetry t_s must be finite")
            if t[0] <= self._last_t or np.any(np.diff(t) <= 0):
                raise GardInvalidArgument(f"telemetry t_s must increase: got {t[0]!r} after {self._last_t!r}"
                                          if t[0] <= self._last_t else "telemetry t_s must increase within a chunk")
            self._buf.append(rows)
            self._buf_rows += len(rows)
            self._last_t = float(t[-1])
            self.rows += len(rows)
            first_t = float(self._buf[0][0, 0])
            if (self._last_t - first_t >= self.flush_s - 1.0 / self.rate_hz - 1e-9
                    or time.monotonic() - self._last_write >= self.flush_s):
                self._flush_locked()
            return self.rows

    def _flush_locked(self) -> None:
        if not self._buf:
            return
        self._write(_member(csv_rows(np.vstack(self._buf))))
        self._buf, self._buf_rows = [], 0

    def flush(self) -> None:
        with self._lock:
            if self._f is not None:
                self._flush_locked()

    def finish(self) -> Finished:
        """Write what is buffered, close, and hash the file (it stays at the
        partial path: the store moves it once the database knows the hash)."""
        with self._lock:
            if self._f is None:
                raise GardInvalidArgument(f"{self.path.name}: already finished")
            self._flush_locked()
            self._f.close()  # also releases the lock
            self._f = None
        return Finished(sha256_of(self.path), self.rows, self.path.stat().st_size)

    def abandon(self) -> None:
        """Close without finishing (the partial file stays, for salvage)."""
        with self._lock:
            if self._f is not None:
                self._f.close()
                self._f = None


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync_dir(d: Path) -> None:
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _members(data: bytes):
    """(text, end offset) of each complete, CRC-checked gzip member in order;
    stops at the first torn or damaged one."""
    pos, piece = 0, 1 << 16
    mv = memoryview(data)
    while pos < len(data):
        d = zlib.decompressobj(wbits=31)  # gzip wrapper: checks each member's CRC-32 and length
        out = []
        i = pos
        try:
            while not d.eof and i < len(data):
                out.append(d.decompress(mv[i:i + piece]))
                i = min(i + piece, len(data))
        except zlib.error:
            return
        if not d.eof:
            return
        end = i - len(d.unused_data)
        yield b"".join(out), end
        pos = end


def decode(data: bytes, what: str) -> tuple[np.ndarray, int]:
    """The rows of a telemetry file's bytes and the length of its valid
    prefix (all of it unless the file was torn)."""
    texts, good = [], 0
    for i, (text, end) in enumerate(_members(data)):
        if i == 0:
            if text != HEADER.encode():
                raise GardIOError(f"{what}: not a GARD telemetry file (header {text[:60]!r})")
        elif not text.endswith(b"\n"):
            break
        else:
            texts.append(text)
        good = end
    if good == 0:
        raise GardIOError(f"{what}: not a GARD telemetry file (no readable header)")
    if not texts:
        return np.zeros((0, len(COLUMNS))), good
    try:
        rows = np.loadtxt(io.BytesIO(b"".join(texts)), delimiter=",", dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise GardIOError(f"{what}: damaged telemetry rows ({e})") from None
    if rows.shape[1] != len(COLUMNS):
        raise GardIOError(f"{what}: rows have {rows.shape[1]} columns, expected {len(COLUMNS)}")
    return rows, good


def read(path: Path, sha256: Optional[str] = None) -> np.ndarray:
    """A finished file's rows; with ``sha256``, the file must match it."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise GardIOError(f"telemetry file {Path(path).name} is missing") from None
    except OSError as e:
        raise GardIOError(f"telemetry file {Path(path).name}: cannot read ({e})") from None
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise GardIOError(f"telemetry file {Path(path).name} is damaged: its SHA-256 no longer matches")
    rows, good = decode(data, Path(path).name)
    if good != len(data):
        raise GardIOError(f"telemetry file {Path(path).name} is damaged after byte {good}")
    return rows


def try_lock(path: Path):
    """An open, exclusively locked file object if nobody is writing ``path``,
    else None (a live writer holds the lock)."""
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return os.fdopen(fd, "r+b")


def salvage(f) -> tuple[int, int]:
    """Cut a dead writer's partial file (open and locked, from
    :func:`try_lock`) after its last complete chunk; (rows kept, bytes)."""
    f.seek(0)
    data = f.read()
    try:
        rows, good = decode(data, "partial telemetry")
    except GardIOError:  # killed before even the header was on disk: an empty recording
        f.seek(0)
        f.truncate()
        f.write(_member(HEADER.encode()))
        rows, good = np.zeros((0, len(COLUMNS))), f.tell()
    f.truncate(good)
    f.flush()
    os.fsync(f.fileno())
    return len(rows), good


def publish(folder: Path, partial: Path, sha256: str) -> Path:
    """Move a finished partial file to its hash's name (durably)."""
    dest = Path(folder) / final_name(sha256)
    dest.parent.mkdir(parents=True, exist_ok=True)
    os.replace(partial, dest)
    _fsync_dir(dest.parent)
    _fsync_dir(partial.parent)
    return dest
