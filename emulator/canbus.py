"""Classic CAN in virtual time: frame timing, ID arbitration, error counters.

Nodes attach to one :class:`CanBus` through :class:`CanPort` objects and
exchange frames as ``(can_id, bytes)`` inside the process.  Each frame holds
the bus for its bit time at the configured bitrate (``47 + 8*dlc`` bits,
no bit stuffing), the pending frame with the lowest identifier wins
arbitration, and receivers see the frame when its last bit has gone.

Why not python-can's ``virtual`` interface for everything: it deep-copies
every message for every receiver (measured ~8 us per frame per receiver on
the reference machine, see docs/emulator.md), which alone would eat the HIL
budget.  :meth:`CanBus.attach_python_can` bridges the in-process bus to a
python-can ``virtual`` channel so that any python-can/canopen peer can join;
the bridge costs only while it is attached.

Fault hooks: :class:`FrameRule` objects installed in ``bus.rules`` can drop,
delay or corrupt frames whose COB-ID matches; see emulator/faults.py.
"""

from __future__ import annotations

from collections import deque
from typing import Callable, Dict, List, Optional, Tuple

from .clock import Clock
from .seeding import UniformBlock

__all__ = ["CanBus", "CanPort", "FrameRule", "frame_bits"]

SEND_OK = 1
SEND_FULL = 0
SEND_ERROR = -1

ERROR_FRAME_BITS = 20          # error flag + delimiter, the superposition case
BUS_OFF_RECOVERY_BITS = 128 * 11


def frame_bits(dlc: int) -> int:
    """Bits a classic standard-id data frame occupies, interframe space included, without stuffing."""
    return 47 + 8 * dlc


class FrameRule:
    """A fault rule applied to frames whose COB-ID ``match`` accepts.

    ``action`` is ``"drop"`` (the frame never reaches the wire),
    ``"delay"`` (held for ``delay_us`` before it enters arbitration),
    ``"corrupt"`` (delivered with one payload bit flipped: a faulty node or
    gateway, since a real receiver would reject a CRC error) or ``"crc"``
    (destroyed on the wire: receivers discard it, the sender's transmit error
    counter rises by 8 and it retransmits automatically).
    ``probability`` < 1 makes the rule intermittent (seeded).
    """

    ACTIONS = ("drop", "delay", "corrupt", "crc")

    def __init__(self, action: str, match: Callable[[int], bool], probability: float = 1.0,
                 delay_us: int = 0, rng: Optional[UniformBlock] = None, name: str = ""):
        if action not in self.ACTIONS:
            raise ValueError(f"unknown frame rule action {action!r}; expected one of {self.ACTIONS}")
        if not 0.0 <= probability <= 1.0:
            raise ValueError(f"probability must be in [0, 1], got {probability}")
        if action == "delay" and delay_us <= 0:
            raise ValueError(f"delay rule needs delay_us > 0, got {delay_us}")
        if probability < 1.0 and rng is None:
            raise ValueError("an intermittent rule (probability < 1) needs a seeded rng")
        self.action = action
        self.match = match
        self.probability = probability
        self.delay_us = int(delay_us)
        self.rng = rng
        self.name = name or action
        self.hits = 0

    def fires(self, can_id: int) -> bool:
        if not self.match(can_id):
            return False
        if self.probability < 1.0 and self.rng.next() >= self.probability:
            return False
        self.hits += 1
        return True


class CanPort:
    """One node's connection to the bus: transmit FIFOs and either handlers or a receive queue.

    Callback ports (emulated devices) register handlers with :meth:`on` /
    :meth:`set_handlers`; only those identifiers reach them.  Queue ports (the firmware's CAN
    controller) receive every frame into a bounded FIFO read by :meth:`recv`.

    Transmit: queue 0 (``tx``) and, with ``more_depths``, further queues, each a FIFO with its
    own space (``queues``).  Like a CAN controller with a mailbox per queue and identifier
    priority between mailboxes (bxCAN with TXFP = 0, as the STM32 port runs it): the head of
    every queue enters arbitration and the lowest identifier wins.  So a queue keeps its
    order, and a frame that keeps losing arbitration (a heartbeat, 0x7xx, under a flood of
    requests) holds back its own queue only: the firmware's CONTROL, HEARTBEAT and SERVICE
    queues (firmware/include/gard_hal.h, ``can_send``).
    """

    def __init__(self, bus: "CanBus", name: str, queue: bool, rx_depth: int, tx_depth: int,
                 more_depths: Tuple[int, ...] = ()):
        self.bus = bus
        self.name = name
        self.handlers: Dict[int, Callable[[bytes], None]] = {}
        self.catch_all: Optional[Callable[[int, bytes], None]] = None
        self.is_queue = queue
        self.rx: deque = deque()
        self.rx_depth = rx_depth
        self.tx: deque = deque()
        self.tx_depth = tx_depth
        self.queues: List[deque] = [self.tx] + [deque() for _ in more_depths]
        self.depths: List[int] = [tx_depth] + [int(d) for d in more_depths]
        self.full = [0] * len(self.queues)   # frames refused per queue for lack of space
        self.enabled = True          # False: neither sends nor receives (silent node)
        self.bus_off = False
        self.tec = 0                 # transmit error counter
        self.rx_overflows = 0
        self.deliver = self._deliver_queue if queue else self._deliver_catch_all

    def set_handlers(self, handlers: Dict[int, Callable[[bytes], None]]) -> None:
        """Replace this port's receive handlers (its acceptance filter)."""
        self.handlers = dict(handlers)
        self.bus.reroute()

    def on(self, can_id: int, fn: Callable[[bytes], None]) -> None:
        self.handlers[can_id] = fn
        self.bus.reroute()

    def set_catch_all(self, fn: Optional[Callable[[int, bytes], None]]) -> None:
        """``fn(can_id, data)`` for every frame no handler of this port takes."""
        self.catch_all = fn
        self.bus.reroute()

    def send(self, can_id: int, data: bytes, queue: int = 0) -> int:
        """Queue a frame on transmit queue ``queue`` (0 .. len(queues) - 1):
        1 queued, 0 no space in that queue, -1 bus-off or silent."""
        if not 0 <= can_id <= 0x7FF:
            raise ValueError(f"standard CAN id must be 0..0x7FF, got {can_id:#x}")
        if len(data) > 8:
            raise ValueError(f"classic CAN payload is at most 8 bytes, got {len(data)}")
        if not (isinstance(queue, int) and 0 <= queue < len(self.queues)):
            raise ValueError(f"port {self.name!r} has no transmit queue {queue!r}")
        q = self.queues[queue]
        if not self.enabled or self.bus_off:
            return SEND_ERROR
        if len(q) >= self.depths[queue]:
            self.full[queue] += 1
            return SEND_FULL
        self.bus.enqueue(self, can_id, data, q)
        return SEND_OK

    def recv(self) -> Optional[Tuple[int, bytes]]:
        """Oldest received ``(can_id, data)`` or None (queue ports only)."""
        rx = self.rx
        return rx.popleft() if rx else None

    def _deliver_queue(self, can_id: int, data: bytes) -> None:
        if len(self.rx) >= self.rx_depth:
            self.rx_overflows += 1
            return
        self.rx.append((can_id, data))

    def _deliver_catch_all(self, can_id: int, data: bytes) -> None:
        if can_id not in self.handlers:          # handled ids were routed by the bus already
            self.catch_all(can_id, data)


class CanBus:
    """The shared medium.  One frame on the wire at a time; lowest pending id wins."""

    def __init__(self, clock: Clock, bitrate: int = 1_000_000):
        if bitrate <= 0:
            raise ValueError(f"bitrate must be > 0, got {bitrate}")
        self.clock = clock
        self.bitrate = bitrate
        self._bit_us = 1e6 / bitrate
        self._frame_us = [int(round(frame_bits(n) * self._bit_us)) for n in range(9)]
        self.ports: List[CanPort] = []
        self._sinks: List[CanPort] = []                        # queue and catch-all ports: every frame
        self._routes: Dict[int, List[Tuple[CanPort, Callable[[bytes], None]]]] = {}
        self._busy = False
        self._current: Optional[Tuple[int, bytes, CanPort, deque]] = None  # + the queue it left
        self.rules: List[FrameRule] = []
        self.monitors: List[Callable[[int, int, bytes, str], None]] = []
        self.frames = 0
        self.busy_us = 0
        self.error_frames = 0
        self._bridge = None

    # -- topology -----------------------------------------------------------
    def port(self, name: str, queue: bool = False, rx_depth: int = 256, tx_depth: int = 64,
             more_depths: Tuple[int, ...] = ()) -> CanPort:
        p = CanPort(self, name, queue, rx_depth, tx_depth, more_depths)
        self.ports.append(p)
        self.reroute()
        return p

    def reroute(self) -> None:
        """Rebuild the acceptance table after a port's handlers changed (emulated hardware filters)."""
        routes: Dict[int, List[Tuple[CanPort, Callable[[bytes], None]]]] = {}
        for p in self.ports:
            for cid, fn in p.handlers.items():
                routes.setdefault(cid, []).append((p, fn))
        self._routes = routes
        self._sinks = [p for p in self.ports if p.is_queue or p.catch_all is not None]

    def add_monitor(self, fn: Callable[[int, int, bytes, str], None]) -> None:
        """``fn(t_us, can_id, data, sender_name)`` for every frame that completes on the wire."""
        self.monitors.append(fn)

    @property
    def load(self) -> float:
        """Fraction of elapsed virtual time the wire was busy."""
        now = self.clock.now_us
        return self.busy_us / now if now else 0.0

    # -- arbitration and timing ----------------------------------------------
    def _pick(self) -> Optional[Tuple[int, bytes, CanPort, deque]]:
        best = None
        best_id = 0x800
        for p in self.ports:
            if p.enabled and not p.bus_off:
                for tx in p.queues:
                    if tx:
                        cid = tx[0][0]
                        if cid < best_id:
                            best_id = cid
                            best = tx
                            best_port = p
        if best is None:
            return None
        cid, data = best.popleft()
        return cid, data, best_port, best

    def enqueue(self, port: CanPort, can_id: int, data: bytes, q: deque) -> None:
        """``port``'s frame enters its transmit queue ``q`` (the port has checked it): the fault
        rules see it first (they may drop or hold it), and an idle bus starts arbitration."""
        if self.rules and self._apply_tx_rules(port, can_id, data, q):
            return
        q.append((can_id, data))
        if not self._busy:
            self._start()

    def _start(self) -> None:
        nxt = self._pick()
        if nxt is None:
            return
        self._busy = True
        self._current = nxt
        self.clock.call_at(self.clock.now_us + self._frame_us[len(nxt[1])], self._on_complete)

    def _on_complete(self) -> None:
        clock = self.clock
        frame_us = self._frame_us
        ports = self.ports
        while True:
            cid, data, sender, sent_from = self._current
            self.busy_us += frame_us[len(data)]
            if self.rules:
                data = self._apply_wire_rules(sender, cid, data, sent_from)
            if data is not None:
                self.frames += 1
                if sender.tec:
                    sender.tec -= 1
                if self.monitors:
                    for m in self.monitors:
                        m(clock.now_us, cid, data, sender.name)
                for p in self._sinks:
                    if p is not sender and p.enabled:
                        if p.is_queue:                   # inline of CanPort._deliver_queue
                            rx = p.rx
                            if len(rx) < p.rx_depth:
                                rx.append((cid, data))
                            else:
                                p.rx_overflows += 1
                        else:
                            p.deliver(cid, data)
                route = self._routes.get(cid)          # re-read: a handler may have rerouted
                if route is not None:
                    for p, fn in route:
                        if p is not sender and p.enabled:
                            fn(data)
            # arbitration for the next frame (inline _pick: this loop is the bus's hot path)
            best = None
            best_id = 0x800
            for p in ports:
                if p.enabled and not p.bus_off:
                    for tx in p.queues:
                        if tx:
                            c = tx[0][0]
                            if c < best_id:
                                best_id = c
                                best = tx
                                best_port = p
            if best is None:
                self._busy = False
                self._current = None
                return
            c, d = best.popleft()
            self._current = (c, d, best_port, best)
            t_done = clock.now_us + frame_us[len(d)]
            if not clock.advance_inline(t_done):
                clock.call_at(t_done, self._on_complete)
                return

    # -- fault rules --------------------------------------------------------
    def _apply_tx_rules(self, port: CanPort, can_id: int, data: bytes, q: deque) -> bool:
        """Rules acting before arbitration.  True if the frame was consumed."""
        for r in self.rules:
            if r.action == "drop" and r.fires(can_id):
                return True
            if r.action == "delay" and r.fires(can_id):
                self.clock.call_later(r.delay_us, self._release_delayed, port, can_id, data, q)
                return True
        return False

    def _release_delayed(self, port: CanPort, can_id: int, data: bytes, q: deque) -> None:
        if not port.enabled or port.bus_off:
            return
        q.append((can_id, data))
        if not self._busy:
            self._start()

    def _apply_wire_rules(self, sender: CanPort, cid: int, data: bytes, q: deque) -> Optional[bytes]:
        """Rules acting on the wire: the payload to deliver, or None if the frame was destroyed."""
        for r in self.rules:
            if r.action == "crc" and r.fires(cid):
                self.error_frames += 1
                self.busy_us += int(round(ERROR_FRAME_BITS * self._bit_us))
                sender.tec += 8
                if sender.tec >= 256:
                    self._go_bus_off(sender)
                else:
                    q.appendleft((cid, data))           # automatic retransmission
                return None
            if r.action == "corrupt" and data and r.fires(cid):
                bit = int(r.rng.next() * len(data) * 8) if r.rng is not None else 0
                b = bytearray(data)
                b[bit >> 3] ^= 1 << (bit & 7)
                return bytes(b)
        return data

    def _go_bus_off(self, port: CanPort) -> None:
        port.bus_off = True
        for q in port.queues:
            q.clear()
        recovery_us = int(round(BUS_OFF_RECOVERY_BITS * self._bit_us))
        self.clock.call_later(recovery_us, self._recover, port)

    def _recover(self, port: CanPort) -> None:
        port.bus_off = False
        port.tec = 0
        self.kick()

    def kick(self) -> None:
        """Start arbitration if frames wait while the wire is idle (after a port comes back)."""
        if not self._busy:
            self._start()

    # -- python-can bridge -----------------------------------------------------
    def attach_python_can(self, channel: str, poll_us: int = 250,
                          out_filter: Optional[Callable[[int], bool]] = None) -> "PythonCanBridge":
        """Mirror this bus onto python-can ``virtual`` channel ``channel`` (both directions).
        ``out_filter(can_id)`` selects the frames forwarded to python-can (a PC adapter's
        acceptance filter; default every frame)."""
        if self._bridge is not None:
            raise RuntimeError("a python-can bridge is already attached")
        self._bridge = PythonCanBridge(self, channel, poll_us, out_filter)
        return self._bridge

    def detach_python_can(self) -> None:
        if self._bridge is not None:
            self._bridge.close()
            self._bridge = None


class PythonCanBridge:
    """Forwards frames between the in-process bus and a python-can ``virtual`` channel.

    Outbound frames are sent on a python-can VirtualBus as they complete on
    the emulated wire; inbound frames are polled every ``poll_us`` of virtual
    time and enter arbitration like any other node's.  Thread-safe with
    respect to peers running their own Notifier threads (python-can's queues
    carry the frames across).
    """

    def __init__(self, bus: CanBus, channel: str, poll_us: int,
                 out_filter: Optional[Callable[[int], bool]] = None):
        import can  # imported here: the fast path never needs python-can

        self._can = can
        self.bus = bus
        self.channel = channel
        self.vbus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.port = bus.port(f"python-can:{channel}", queue=False, tx_depth=1024)
        self.port.set_catch_all(self._out)
        self.connected = True
        self.out_filter = out_filter
        self.dropped_remote = 0
        self._poll = bus.clock.call_every(poll_us, self._poll_in)

    def _out(self, can_id: int, data: bytes) -> None:
        if self.connected and (self.out_filter is None or self.out_filter(can_id)):
            self.vbus.send(self._can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def _poll_in(self) -> None:
        vbus = self.vbus
        while True:
            msg = vbus.recv(0)
            if msg is None:
                return
            if not self.connected:
                continue
            if msg.is_remote_frame or msg.is_extended_id or msg.is_error_frame:
                self.dropped_remote += 1
                continue
            self.port.send(msg.arbitration_id, bytes(msg.data))

    def close(self) -> None:
        self._poll.cancel()
        self.port.enabled = False
        self.vbus.shutdown()
