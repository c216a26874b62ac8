"""A Dynamixel Protocol 2.0 bus emulator on a pty: the peer the driver is tested against.

The bus answers from a select-loop thread (dynamixel-sdk gives a status packet about 34 ms
before it times out; this loop answers in well under 1 ms). Servos move toward their goal at
the configured velocity, computed lazily from the monotonic clock whenever the bus is asked.
Faults are injected per servo: hardware-error bits (torque drops, every status carries the
alert bit, REBOOT clears them), no reply, and a corrupt CRC.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Iterable
from dataclasses import dataclass, field

from drivers.dynamixel import control_table as ct
from drivers.dynamixel import protocol as p

FIRMWARE = 38  # a firmware version byte for PING replies


@dataclass
class Fault:
    kind: str  # "no_reply" | "bad_crc"
    remaining: int | None  # None = until cleared


@dataclass
class Servo:
    """One emulated servo: its control table and a continuous position."""

    dxl_id: int
    model: ct.Model
    position: float = 0.0  # pulses
    table: bytearray = field(default_factory=lambda: bytearray(ct.TABLE_SIZE))
    faults: list[Fault] = field(default_factory=list)
    _t: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Power-on state: table defaults, torque off, present position kept."""
        m = self.model
        t = self.table
        t[:] = bytes(ct.TABLE_SIZE)
        t[ct.MODEL_NUMBER : ct.MODEL_NUMBER + 2] = m.number.to_bytes(2, "little")
        t[ct.FIRMWARE_VERSION] = FIRMWARE
        t[ct.ID] = self.dxl_id
        t[ct.OPERATING_MODE] = ct.MODE_POSITION
        self._put(ct.VELOCITY_LIMIT, m.default_velocity_limit)
        self._put(ct.MAX_POSITION_LIMIT, m.max_position)
        self._put(ct.MIN_POSITION_LIMIT, m.min_position)
        self._put(ct.GOAL_POSITION, round(self.position))
        t[ct.STATUS_RETURN_LEVEL] = 2
        self._t = time.monotonic()
        self._refresh(self._t)

    def _put(self, addr: int, value: int, size: int = 4) -> None:
        self.table[addr : addr + size] = (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")

    def get(self, addr: int, size: int = 4, signed: bool = True) -> int:
        raw = int.from_bytes(self.table[addr : addr + size], "little")
        return p.signed(raw, size) if signed else raw

    @property
    def hardware_error(self) -> int:
        return self.table[ct.HARDWARE_ERROR]

    @property
    def torque(self) -> bool:
        return bool(self.table[ct.TORQUE_ENABLE])

    def advance(self, now: float, time_scale: float = 1.0) -> None:
        dt = max(0.0, now - self._t) * time_scale
        self._t = now
        moving = False
        velocity = 0.0  # pulses/s, signed
        if self.torque and dt > 0:
            limit = self.get(ct.VELOCITY_LIMIT, signed=False)
            goal_v = self.get(ct.GOAL_VELOCITY)
            lo, hi = self.get(ct.MIN_POSITION_LIMIT), self.get(ct.MAX_POSITION_LIMIT)
            if self.table[ct.OPERATING_MODE] == ct.MODE_VELOCITY:
                units = max(-limit, min(limit, goal_v))
                velocity = self.model.pulses_per_second(units)
                self.position = min(hi, max(lo, self.position + velocity * dt))
                moving = units != 0
            else:
                # Old PRO firmware: in position mode Goal Velocity is the speed of the move,
                # 0 meaning "the Velocity Limit".
                units = min(abs(goal_v), limit) if goal_v else limit
                speed = self.model.pulses_per_second(units)
                err = self.get(ct.GOAL_POSITION) - self.position
                step = min(abs(err), speed * dt)
                self.position += step if err > 0 else -step
                velocity = (step if err > 0 else -step) / dt
                moving = abs(self.get(ct.GOAL_POSITION) - self.position) >= 1.0
        self._refresh(now, moving, velocity)

    def _refresh(self, now: float, moving: bool = False, velocity: float = 0.0) -> None:
        self._put(ct.PRESENT_POSITION, round(self.position))
        units = round(velocity * 60.0 / self.model.pulses_per_rev / self.model.rpm_per_unit)
        self._put(ct.PRESENT_VELOCITY, units)
        self.table[ct.MOVING] = int(moving)
        self._put(ct.PRESENT_VOLTAGE, 296, 2)  # 29.6 V, the UGV's 8-cell LiPo
        self.table[ct.PRESENT_TEMPERATURE] = 35

    def take_fault(self) -> str | None:
        """The fault that applies to the next reply, if any (consuming one count)."""
        for f in self.faults:
            if f.remaining is None or f.remaining > 0:
                if f.remaining is not None:
                    f.remaining -= 1
                return f.kind
        self.faults = [f for f in self.faults if f.remaining is None or f.remaining > 0]
        return None


class EmulatedBus:
    """A pty that behaves like an RS-485 bus with the given servos on it."""

    def __init__(self, servos: Iterable[tuple[int, ct.Model]], time_scale: float = 1.0) -> None:
        self.servos: dict[int, Servo] = {i: Servo(i, m) for i, m in servos}
        self.time_scale = time_scale
        self.packets_seen = 0
        self.crc_errors = 0
        self._lock = threading.Lock()
        self._master = -1
        self._slave = -1
        self._wake_r, self._wake_w = -1, -1
        self._thread: threading.Thread | None = None
        self.path = ""

    # -- lifecycle -------------------------------------------------------------------
    def start(self) -> str:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._loop, name="dxl-bus", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        if self._thread is None:
            return
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._thread = None

    def __enter__(self) -> EmulatedBus:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- fault injection and inspection ---------------------------------------------
    def inject_hardware_error(self, dxl_id: int, bits: int = ct.HW_OVERLOAD) -> None:
        with self._lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic(), self.time_scale)
            s.table[ct.HARDWARE_ERROR] = bits
            s.table[ct.TORQUE_ENABLE] = 0  # a hardware error drops torque, as on the device

    def inject(self, dxl_id: int, kind: str, count: int | None = None) -> None:
        if kind not in ("no_reply", "bad_crc"):
            raise ValueError(f"unknown fault {kind!r} (no_reply, bad_crc)")
        with self._lock:
            self.servos[dxl_id].faults.append(Fault(kind, count))

    def clear_faults(self, dxl_id: int | None = None) -> None:
        with self._lock:
            for i, s in self.servos.items():
                if dxl_id is None or i == dxl_id:
                    s.faults.clear()

    def position(self, dxl_id: int) -> float:
        """Present position in pulses (the truth, for tests and the simulator)."""
        with self._lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic(), self.time_scale)
            return s.position

    # -- the bus -----------------------------------------------------------------------
    def _loop(self) -> None:
        parser = p.Parser()
        while True:
            ready, _, _ = select.select([self._master, self._wake_r], [], [])
            if self._wake_r in ready:
                return
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            for pkt in parser.feed(data):
                with self._lock:
                    out = self._handle(pkt)
                if out:
                    os.write(self._master, out)

    def _reply(self, s: Servo, error: int, params: bytes = b"") -> bytes:
        fault = s.take_fault()
        if fault == "no_reply":
            return b""
        if s.hardware_error:
            error |= p.ALERT
        return p.status(s.dxl_id, error, params, corrupt_crc=fault == "bad_crc")

    def _handle(self, pkt: p.Packet) -> bytes:
        self.packets_seen += 1
        if not pkt.crc_ok:
            # A servo answers a corrupt instruction with a CRC error (if it is addressed).
            self.crc_errors += 1
            s = self.servos.get(pkt.dxl_id)
            return self._reply(s, p.ERR_CRC) if s else b""
        now = time.monotonic()
        for s in self.servos.values():
            s.advance(now, self.time_scale)
        inst, prm = pkt.instruction, pkt.params
        if pkt.dxl_id == p.BROADCAST_ID:
            if inst == p.PING:
                return b"".join(
                    self._reply(s, 0, s.model.number.to_bytes(2, "little") + bytes([FIRMWARE]))
                    for s in self.servos.values()
                )
            if inst == p.SYNC_WRITE:
                self._sync_write(prm)
                return b""
            if inst == p.SYNC_READ:
                return self._sync_read(prm)
            return b""
        s = self.servos.get(pkt.dxl_id)
        if s is None:
            return b""  # nobody with that ID on the bus: silence, like the real thing
        if inst == p.PING:
            return self._reply(s, 0, s.model.number.to_bytes(2, "little") + bytes([FIRMWARE]))
        if inst == p.READ:
            if len(prm) != 4:
                return self._reply(s, p.ERR_DATA_LENGTH)
            addr, size = int.from_bytes(prm[:2], "little"), int.from_bytes(prm[2:], "little")
            if addr + size > ct.TABLE_SIZE:
                return self._reply(s, p.ERR_ACCESS)
            return self._reply(s, 0, bytes(s.table[addr : addr + size]))
        if inst == p.WRITE:
            if len(prm) < 3:
                return self._reply(s, p.ERR_DATA_LENGTH)
            err = self._write(s, int.from_bytes(prm[:2], "little"), prm[2:])
            return self._reply(s, err)
        if inst == p.REBOOT:
            out = self._reply(s, 0)
            s.faults.clear()
            s.reset()
            return out
        return self._reply(s, p.ERR_INSTRUCTION)

    def _write(self, s: Servo, addr: int, data: bytes) -> int:
        if addr + len(data) > ct.TABLE_SIZE:
            return p.ERR_ACCESS
        if addr < ct.TORQUE_ENABLE and s.torque:
            return p.ERR_ACCESS  # EEPROM area is locked while torque is on
        if addr <= ct.TORQUE_ENABLE < addr + len(data) and s.hardware_error:
            return p.ERR_RESULT_FAIL  # torque stays off until a reboot clears the error
        if addr == ct.GOAL_POSITION and len(data) >= 4:
            goal = p.signed(int.from_bytes(data[:4], "little"), 4)
            if not s.get(ct.MIN_POSITION_LIMIT) <= goal <= s.get(ct.MAX_POSITION_LIMIT):
                return p.ERR_DATA_LIMIT
        if addr <= ct.PRESENT_POSITION < addr + len(data):
            return p.ERR_ACCESS  # read-only
        s.table[addr : addr + len(data)] = data
        return 0

    def _sync_write(self, prm: bytes) -> None:
        addr, size = int.from_bytes(prm[:2], "little"), int.from_bytes(prm[2:4], "little")
        body = prm[4:]
        for i in range(0, len(body) - size, size + 1):
            s = self.servos.get(body[i])
            if s is not None:
                self._write(s, addr, body[i + 1 : i + 1 + size])

    def _sync_read(self, prm: bytes) -> bytes:
        addr, size = int.from_bytes(prm[:2], "little"), int.from_bytes(prm[2:4], "little")
        out = b""
        for dxl_id in prm[4:]:
            s = self.servos.get(dxl_id)
            if s is not None:
                out += self._reply(s, 0, bytes(s.table[addr : addr + size]))
        return out


UGV_SERVOS: tuple[tuple[int, ct.Model], ...] = (
    (1, ct.H54_200_S500_R),
    (2, ct.H54_200_S500_R),
    (3, ct.H54_200_S500_R),
    (4, ct.H54_200_S500_R),
    (5, ct.L42_10_S300_R),
    (6, ct.L42_10_S300_R),
    (7, ct.L42_10_S300_R),
)
