"""The fake controller's stand-in for ur-rtde's control script (`rtde_control.script`).

The real script loops on input_int_register_0 (the command id) and input_double/int registers
(arguments), writes output_int_register_0 = 1 when ready for a command and = 2 when done, and
reports async progress in output_int_register_2. This class executes the same register protocol
against the simulated arm; a command it does not emulate halts the program with a message,
as a script runtime error would, so a client never gets a silently wrong answer.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

import numpy as np

from drivers.ur import kinematics as kin
from drivers.ur.fake_arm import RUNTIME_PLAYING, RUNTIME_STOPPED, FakeArm

# Command ids (ur-rtde RTDE::RobotCommand::Type).
NO_CMD, MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK = 0, 1, 2, 3, 4
SET_PAYLOAD, SET_TCP, PROTECTIVE_STOP, STOPL, STOPJ = 17, 29, 31, 33, 34
IS_POSE_OK, IS_JOINTS_OK, GET_TCP_OFFSET = 36, 37, 40
FK_DEFAULT, FK_ARGS, IK_DEFAULT, IK_ARGS, IS_STEADY = 43, 44, 46, 30, 47
FLANGE_POSE, SET_GRAVITY, IK_HAS_DEFAULT, IK_HAS_ARGS, SET_TARGET_PAYLOAD = 58, 59, 60, 61, 65
STOP_SCRIPT = 255

READY, EXECUTING, DONE = "ready", "executing", "done"


class ControlProgram:
    """Executes ur-rtde commands from the shared input registers; call `step()` periodically."""

    def __init__(self, arm: FakeArm, inputs: dict[str, object], outputs: dict[str, object]) -> None:
        self.arm = arm
        self.inputs = inputs
        self.outputs = outputs
        self.lock = threading.RLock()
        self.runtime_state = RUNTIME_STOPPED
        self.phase = READY
        self.async_active = False
        self._wr_count = 0
        self._op_id = 0
        self.messages: list[str] = []
        # Set by the controller: True once every RTDE stream has sent a sample taken at or
        # after the given sim time. "Done" waits for it, so a client that reads the receive
        # interface right after a move returns sees the final pose, whatever the stream rates.
        self.streams_caught_up: Callable[[float], bool] = lambda t: True
        self._still_since: float | None = None

    # -- registers ------------------------------------------------------------------------
    def _d(self, i: int) -> float:
        return float(self.inputs.get(f"input_double_register_{i}", 0.0))  # type: ignore[arg-type]

    def _i(self, i: int) -> int:
        return int(self.inputs.get(f"input_int_register_{i}", 0))  # type: ignore[call-overload]

    def _vec(self, start: int) -> list[float]:
        return [self._d(start + k) for k in range(6)]

    def _out_int(self, i: int, v: int) -> None:
        self.outputs[f"output_int_register_{i}"] = int(v)

    def _out_vec(self, values: np.ndarray | list[float]) -> None:
        for k, v in enumerate(values):
            self.outputs[f"output_double_register_{k}"] = float(v)

    def _progress(self, value: int) -> None:
        """write_async_progress_register of the real script (bit layout copied from it)."""
        self._wr_count = 0 if self._wr_count >= 127 else self._wr_count + 1
        if value == 0:
            self._op_id = 0 if self._op_id >= 127 else self._op_id + 1
        reg = (self._wr_count << 16) + (self._op_id << 24)
        if value >= 0:
            reg += value + 32768
        self._out_int(2, reg)

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> None:
        with self.lock:
            self.runtime_state = RUNTIME_PLAYING
            self.phase = READY
            self.async_active = False
            self._progress(-1)
            self._out_int(0, 1)

    def halt(self, message: str = "") -> None:
        with self.lock:
            if message:
                self.messages.append(message)
                print(f"fake-ur: {message}", file=sys.stderr, flush=True)
            self.arm.halt()
            self.runtime_state = RUNTIME_STOPPED
            self.phase = READY
            self.async_active = False
            self._out_int(0, 0)

    @property
    def playing(self) -> bool:
        return self.runtime_state == RUNTIME_PLAYING

    def step(self) -> None:
        with self.lock:
            if not self.playing:
                return
            state = self.arm.sample()
            if self.arm.protective_stop:
                self.halt(self.arm.last_error or "protective stop")
                return
            if state.moving:
                self._still_since = None
            elif self._still_since is None:
                self._still_since = state.sim_time
            settled = not state.moving and self.streams_caught_up(self._still_since)
            if self.async_active and settled:
                self.async_active = False
                self._progress(-1)
            cmd = self._i(0)
            if self.phase == READY and cmd != NO_CMD:
                self._execute(cmd)
            elif self.phase == EXECUTING and settled:
                self._done()
            elif self.phase == DONE and cmd == NO_CMD:
                self.phase = READY
                self._out_int(0, 1)

    def _done(self) -> None:
        self.phase = DONE
        self._out_int(0, 2)

    # -- commands -------------------------------------------------------------------------
    def _execute(self, cmd: int) -> None:
        arm = self.arm
        try:
            if cmd == STOP_SCRIPT:
                arm.stop(10.0)
                self.halt()
                return
            if cmd in (MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK):
                self._move(cmd)
                return
            if cmd in (STOPL, STOPJ):
                if self.async_active:
                    self.async_active = False
                    self._progress(-1)
                arm.stop(max(self._d(0), 1e-3))
                if self._i(1):
                    self._done()
                else:
                    self.phase = EXECUTING
                return
            self._query(cmd)
            self._done()
        except (kin.IKError, ValueError) as e:
            self.halt(f"command {cmd}: {e}")

    def _move(self, cmd: int) -> None:
        arm = self.arm
        v, a, is_async = self._d(6), self._d(7), bool(self._i(1))
        if cmd == MOVEJ:
            arm.move_j(self._vec(0), v, a)
        elif cmd == MOVEJ_IK:
            arm.move_j(list(kin.inverse(self._vec(0), arm.sample().q, arm.tcp_offset)), v, a)
        elif cmd == MOVEL:
            arm.move_l(self._vec(0), v, a)
        else:
            arm.move_l(list(kin.forward(self._vec(0), arm.tcp_offset)), v, a)
        if is_async:
            self.async_active = True
            self._progress(0)
            self._done()
        else:
            self.phase = EXECUTING

    def _query(self, cmd: int) -> None:
        arm = self.arm
        state = arm.sample()
        if cmd == SET_TCP:
            arm.set_tcp(self._vec(0))
        elif cmd == PROTECTIVE_STOP:
            arm.trigger_protective_stop("protective stop requested by triggerProtectiveStop()")
        elif cmd in (SET_PAYLOAD, SET_GRAVITY, SET_TARGET_PAYLOAD):
            pass  # the fake has no dynamics; payload does not change motion
        elif cmd == GET_TCP_OFFSET:
            self._out_vec(arm.tcp_offset)
        elif cmd == FK_DEFAULT:
            self._out_vec(state.tcp_pose)
        elif cmd == FK_ARGS:
            self._out_vec(kin.forward(self._vec(0), arm.tcp_offset))
        elif cmd == FLANGE_POSE:
            self._out_vec(kin.forward(state.q))
        elif cmd in (IK_DEFAULT, IK_ARGS):
            seed = self._vec(6) if cmd == IK_ARGS else state.q
            self._out_vec(kin.inverse(self._vec(0), seed, arm.tcp_offset))
        elif cmd in (IK_HAS_DEFAULT, IK_HAS_ARGS):
            seed = self._vec(6) if cmd == IK_HAS_ARGS else state.q
            try:
                kin.inverse(self._vec(0), seed, arm.tcp_offset)
                self._out_int(1, 1)
            except kin.IKError:
                self._out_int(1, 0)
        elif cmd == IS_STEADY:
            self._out_int(1, 0 if state.moving else 1)
        elif cmd == IS_JOINTS_OK:
            self._out_int(1, int(kin.within_limits(self._vec(0))))
        elif cmd == IS_POSE_OK:
            try:
                kin.inverse(self._vec(0), state.q, arm.tcp_offset)
                self._out_int(1, 1)
            except kin.IKError:
                self._out_int(1, 0)
        else:
            raise ValueError(f"not emulated by the fake controller (ur-rtde command id {cmd})")
