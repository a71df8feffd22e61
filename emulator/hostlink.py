"""The firmware's serial link to the PC (USB CDC / UART), as two byte streams.

Not part of docs/hil-contract.md yet: a proposal for the firmware's host
port (``hal.host_write`` / ``hal.host_read``).  Bytes arrive at the other end
``latency_us`` after they are written; a link-loss fault discards what is
written in either direction while it lasts, as a pulled cable would.
"""

from __future__ import annotations

from collections import deque

from .clock import Clock

__all__ = ["HostLink"]


class HostLink:
    def __init__(self, clock: Clock, latency_us: int = 200, buffer_bytes: int = 4096):
        if latency_us < 0 or buffer_bytes <= 0:
            raise ValueError("latency must be >= 0 us and the buffer > 0 bytes")
        self.clock = clock
        self.latency_us = latency_us
        self.buffer_bytes = buffer_bytes
        self.connected = True
        self._to_host: deque = deque()
        self._to_device: deque = deque()
        self.lost_bytes = 0

    def _write(self, queue: deque, data: bytes) -> int:
        if not self.connected:
            self.lost_bytes += len(data)
            return len(data)
        room = self.buffer_bytes - len(queue)
        chunk = bytes(data[:max(0, room)])
        if chunk:
            self.clock.call_later(self.latency_us, queue.extend, chunk)
        return len(chunk)

    @staticmethod
    def _read(queue: deque, max_bytes: int) -> bytes:
        n = min(max_bytes, len(queue))
        return bytes(queue.popleft() for _ in range(n))

    # firmware side
    def device_write(self, data: bytes) -> int:
        """Bytes accepted (fewer than given when the buffer is full)."""
        return self._write(self._to_host, data)

    def device_read(self, max_bytes: int = 64) -> bytes:
        return self._read(self._to_device, max_bytes)

    # PC side
    def host_write(self, data: bytes) -> int:
        return self._write(self._to_device, data)

    def host_read(self, max_bytes: int = 4096) -> bytes:
        return self._read(self._to_host, max_bytes)
