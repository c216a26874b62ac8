"""A protocol-level fake UR controller: RTDE (30004), dashboard (29999), script (30003).

Run it in its own process (ur-rtde's C++ calls hold the GIL, so a fake in the client's process
deadlocks). A fourth port on the same address, CONTROL_PORT, takes JSON lines from tests and
the simulator: inject a protective stop, close the contact switch, place surfaces, read state.
"""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from collections.abc import Callable

from drivers.ur import rtde_wire as w
from drivers.ur.fake_arm import (
    ROBOT_MODE_RUNNING,
    STATUS_POWER_ON,
    STATUS_PROGRAM_RUNNING,
    ArmState,
    FakeArm,
)
from drivers.ur.fake_channel import control_request
from drivers.ur.fake_dashboard import dashboard_reply
from drivers.ur.fake_program import ControlProgram

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT, CONTROL_PORT = 30004, 29999, 30003, 30100
CONTROLLER_VERSION = (5, 11, 1, 108318)  # also the PolyScope version the dashboard reports
MAX_FREQUENCY = 500.0


class FakeController:
    """Serves all ports on `host` until stop(); state lives in one FakeArm and ControlProgram."""

    def __init__(
        self,
        host: str,
        time_scale: float = 1.0,
        contact_input: int = 0,
        unlock_delay: float = 5.0,
        control_port: int = CONTROL_PORT,
    ) -> None:
        self.host = host
        self.arm = FakeArm(time_scale=time_scale, contact_input=contact_input)
        self.inputs: dict[str, object] = {}
        self.outputs: dict[str, object] = {}
        self.program = ControlProgram(self.arm, self.inputs, self.outputs)
        self.unlock_delay = unlock_delay  # sim seconds before a protective stop may be unlocked
        self.control_port = control_port
        self.scripts_received = 0
        self._stop = threading.Event()
        self._listeners: list[socket.socket] = []
        self._conns: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._streams: dict[int, float] = {}  # stream id -> sim time of its last sample sent
        self.program.streams_caught_up = self._streams_caught_up

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> None:
        """Bind every port (raises OSError if one is taken) and start serving."""
        for port, handler in (
            (RTDE_PORT, self._rtde_conn),
            (DASHBOARD_PORT, self._dashboard_conn),
            (SCRIPT_PORT, self._script_conn),
            (self.control_port, self._control_conn),
        ):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.host, port))
            s.listen(8)
            s.settimeout(0.2)
            self._listeners.append(s)
            threading.Thread(target=self._accept, args=(s, handler), daemon=True).start()
        threading.Thread(target=self._program_loop, daemon=True).start()

    def stop(self) -> None:
        self._stop.set()
        for s in self._listeners:
            s.close()
        with self._lock:
            for c in list(self._conns):
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                c.close()

    def wait(self, timeout: float | None = None) -> bool:
        return self._stop.wait(timeout)

    def _accept(self, s: socket.socket, handler: Callable[[socket.socket], None]) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = s.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._conns.add(conn)
            threading.Thread(target=self._serve, args=(conn, handler), daemon=True).start()

    def _serve(self, conn: socket.socket, handler: Callable[[socket.socket], None]) -> None:
        try:
            handler(conn)
        except (OSError, ConnectionError, struct.error):
            pass
        finally:
            with self._lock:
                self._conns.discard(conn)
            conn.close()

    def _streams_caught_up(self, t: float) -> bool:
        with self._lock:
            return all(sent >= t for sent in self._streams.values())

    def _program_loop(self) -> None:
        while not self._stop.wait(0.001):
            self.program.step()

    # -- RTDE -----------------------------------------------------------------------------
    def _rtde_conn(self, conn: socket.socket) -> None:
        send_lock = threading.Lock()
        inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        output: dict[str, object] = {}
        streaming = threading.Event()
        closed = threading.Event()

        def send(data: bytes) -> None:
            with send_lock:
                conn.sendall(data)

        def stream() -> None:
            period = 1.0 / output["frequency"]  # type: ignore[operator]
            nxt = time.monotonic()
            sid = id(conn)
            try:
                while streaming.is_set() and not closed.is_set() and not self._stop.is_set():
                    sample = self.arm.sample()
                    values = self._output_values(output["names"], sample)  # type: ignore[arg-type]
                    st: struct.Struct = output["struct"]  # type: ignore[assignment]
                    try:
                        send(w.frame(w.DATA_PACKAGE, bytes([1]) + st.pack(*w.flatten(values))))
                    except OSError:
                        return
                    with self._lock:
                        self._streams[sid] = sample.sim_time
                    nxt += period
                    delay = nxt - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    else:
                        nxt = time.monotonic()
            finally:
                with self._lock:
                    self._streams.pop(sid, None)

        try:
            while not self._stop.is_set():
                header = _recv_exact(conn, 3)
                size, kind = struct.unpack(">HB", header)
                payload = _recv_exact(conn, size - 3)
                if kind == w.V_REQUEST_PROTOCOL_VERSION:
                    (version,) = struct.unpack(">H", payload)
                    send(w.frame(kind, bytes([1 if version in (1, 2) else 0])))
                elif kind == w.V_GET_URCONTROL_VERSION:
                    send(w.frame(kind, struct.pack(">IIII", *CONTROLLER_VERSION)))
                elif kind == w.SETUP_OUTPUTS:
                    (freq,) = struct.unpack(">d", payload[:8])
                    names = _names(payload[8:])
                    types = [w.variable_type(n, output=True) for n in names]
                    if "NOT_FOUND" not in types:
                        output.update(
                            names=names,
                            frequency=min(max(freq, 1.0), MAX_FREQUENCY),
                            struct=w.recipe_struct(types),
                        )
                    send(w.frame(kind, bytes([1]) + ",".join(types).encode()))
                elif kind == w.SETUP_INPUTS:
                    names = _names(payload)
                    types = [w.variable_type(n, output=False) for n in names]
                    rid = len(inputs) + 1
                    if "NOT_FOUND" not in types:
                        inputs[rid] = (names, types, w.recipe_struct(types))
                    else:
                        rid = 0
                    send(w.frame(kind, bytes([rid]) + ",".join(types).encode()))
                elif kind == w.START:
                    ok = "struct" in output
                    send(w.frame(kind, bytes([int(ok)])))
                    if ok and not streaming.is_set():
                        streaming.set()
                        threading.Thread(target=stream, daemon=True).start()
                elif kind == w.PAUSE:
                    streaming.clear()
                    send(w.frame(kind, bytes([1])))
                elif kind == w.DATA_PACKAGE:
                    recipe = inputs.get(payload[0])
                    if recipe is not None:
                        names, types, st = recipe
                        values = w.unflatten(types, st.unpack(payload[1 : 1 + st.size]))
                        self._apply_inputs(dict(zip(names, values, strict=True)))
                elif kind == w.TEXT_MESSAGE:
                    pass
        finally:
            closed.set()
            streaming.clear()

    def _apply_inputs(self, values: dict[str, object]) -> None:
        with self.program.lock:
            self.inputs.update(values)
        for mask_name, value_name, shift in (
            ("standard_digital_output_mask", "standard_digital_output", 0),
            ("configurable_digital_output_mask", "configurable_digital_output", 8),
            ("tool_digital_output_mask", "tool_digital_output", 16),
        ):
            mask = int(values.get(mask_name, 0))  # type: ignore[call-overload]
            if mask:
                self.arm.set_outputs(mask, int(values.get(value_name, 0)), shift)  # type: ignore[call-overload]

    def _output_values(self, names: list[str], st: ArmState) -> list[object]:
        prog = self.program
        status = STATUS_POWER_ON | (STATUS_PROGRAM_RUNNING if prog.playing else 0)
        fields: dict[str, object] = {
            "timestamp": st.sim_time,
            "actual_q": list(st.q),
            "target_q": list(st.q),
            "actual_qd": list(st.qd),
            "target_qd": list(st.qd),
            "actual_TCP_pose": list(st.tcp_pose),
            "target_TCP_pose": list(st.tcp_pose),
            "actual_TCP_speed": list(st.tcp_speed),
            "target_TCP_speed": list(st.tcp_speed),
            "actual_digital_input_bits": st.digital_in,
            "actual_digital_output_bits": st.digital_out,
            "robot_mode": ROBOT_MODE_RUNNING,
            "joint_mode": [253] * 6,  # JOINT_RUNNING_MODE
            "safety_mode": st.safety_mode,
            "safety_status": st.safety_mode,
            "safety_status_bits": st.safety_status_bits,
            "robot_status_bits": status,
            "runtime_state": prog.runtime_state,
            "speed_scaling": 1.0,
            "target_speed_fraction": 1.0,
            "actual_main_voltage": 48.0,
            "actual_robot_voltage": 48.0,
            "actual_robot_current": 0.8,
            "actual_joint_voltage": [47.5] * 6,
            "joint_temperatures": [32.0] * 6,
            "actual_execution_time": 0.1,
            "payload": 0.0,
        }
        out: list[object] = []
        for n in names:
            if n in fields:
                out.append(fields[n])
            elif n in self.outputs:
                out.append(self.outputs[n])
            elif n in self.inputs:
                out.append(self.inputs[n])
            else:
                t = w.variable_type(n, output=True)
                out.append(_zero(t))
        return out

    # -- dashboard ------------------------------------------------------------------------
    def _dashboard_conn(self, conn: socket.socket) -> None:
        conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
        f = conn.makefile("rb")
        for raw in f:
            line = raw.decode(errors="replace").strip()
            reply = self._dashboard_reply(line)
            conn.sendall((reply + "\n").encode())
            if line.lower() in ("quit", "shutdown"):
                return

    def _dashboard_reply(self, line: str) -> str:
        return dashboard_reply(line, self.arm, self.program, self.unlock_delay)

    # -- script (30003) -------------------------------------------------------------------
    def _script_conn(self, conn: socket.socket) -> None:
        buf = ""
        while not self._stop.is_set():
            data = conn.recv(65536)
            if not data:
                return
            buf += data.decode(errors="replace")
            while True:
                program, buf = _take_program(buf)
                if program is None:
                    break
                self._run_program(program)

    def _run_program(self, program: str) -> None:
        self.scripts_received += 1
        if "rtde_cmd" in program:  # ur-rtde's control script: we emulate its register protocol
            self.program.start()
        else:
            first = program.strip().splitlines()[0] if program.strip() else ""
            self.program.halt(f"script {first!r}: only ur-rtde's control script is emulated")

    # -- control channel (tests, simulator) -----------------------------------------------
    def _control_conn(self, conn: socket.socket) -> None:
        f = conn.makefile("rb")
        for raw in f:
            try:
                reply = self._control(json.loads(raw))
            except (ValueError, KeyError, TypeError) as e:
                reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
            conn.sendall((json.dumps(reply) + "\n").encode())

    def _control(self, msg: dict) -> dict:
        return control_request(self, msg)


def _names(payload: bytes) -> list[str]:
    # ur-rtde ends its variable list with a comma; the controller ignores the empty name.
    return [n for n in payload.decode().split(",") if n]


def _recv_exact(conn: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = conn.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("client closed")
        buf += chunk
    return buf


def _take_program(buf: str) -> tuple[str | None, str]:
    """Split off the first complete top-level `def ...: ... end` (or `sec`) program."""
    lines = buf.split("\n")
    start = None
    for i, line in enumerate(lines[:-1]):  # the last element is an unfinished line
        if start is None and (line.startswith("def ") or line.startswith("sec ")):
            start = i
        elif start is not None and line.rstrip() == "end":
            return "\n".join(lines[start : i + 1]), "\n".join(lines[i + 1 :])
    return None, buf


def _zero(t: str) -> object:
    if t.startswith("VECTOR6"):
        return [0] * 6 if "INT" in t else [0.0] * 6
    if t == "VECTOR3D":
        return [0.0] * 3
    if t in ("DOUBLE",):
        return 0.0
    if t == "BOOL":
        return False
    return 0
