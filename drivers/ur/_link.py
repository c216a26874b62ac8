"""The parent's end of the ur-rtde worker: start it, call it with deadlines, kill it.

A fresh interpreter (`python -m drivers.ur._worker`, not multiprocessing's spawn, which
re-imports the caller's __main__) gets one end of a socketpair as its Connection. Replies are
read with loop.add_reader, so waiting never blocks the event loop.
"""

from __future__ import annotations

import asyncio
import itertools
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from typing import Any

from drivers.ur import _worker
from drivers.ur.errors import ConnectionLost, UrError


class WorkerLink:
    def __init__(self, host: str, frequency: float, show_output: bool = False) -> None:
        self.host = host
        self.frequency = frequency
        self.show_output = show_output
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._lock = asyncio.Lock()
        self._ids = itertools.count(1)

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    async def start(self, timeout: float) -> None:
        """Start the worker; it connects the three clients. ConnectionLost if it cannot."""
        ours, theirs = socket.socketpair()
        args = [sys.executable, "-m", _worker.__name__, str(theirs.fileno()), self.host]
        args.append(str(self.frequency))
        self._proc = await asyncio.to_thread(
            subprocess.Popen,
            args,
            pass_fds=[theirs.fileno()],
            stdin=subprocess.DEVNULL,
            # ur-rtde narrates its reconnects on stdout/stderr; our errors carry what matters.
            stdout=subprocess.DEVNULL,
            stderr=None if self.show_output else subprocess.DEVNULL,
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        try:
            kind, detail = await self._recv(timeout)
        except ConnectionLost as e:
            self.kill()
            raise ConnectionLost(f"UR {self.host}: connecting failed: {e}") from None
        if kind != "ready":
            self.kill()
            raise ConnectionLost(f"UR {self.host}: cannot connect: {detail}")

    async def call(self, method: str, args: tuple[Any, ...], timeout: float) -> Any:
        async with self._lock:
            conn = self._conn
            if conn is None or not self.alive:
                raise ConnectionLost(f"UR {self.host}: not connected")
            rid = next(self._ids)
            try:
                conn.send((rid, method, args))
                while True:  # a reply to a call that was cancelled mid-wait may come first
                    reply = await self._recv(timeout)
                    if reply[0] == rid:
                        break
            except (ConnectionLost, OSError) as e:
                self.kill()
                raise ConnectionLost(str(e)) from None
        _, ok, result = reply
        if not ok:
            raise UrError(f"UR {self.host}: {method} failed: {result}")
        return result

    async def close(self, timeout: float = 3.0) -> None:
        """Ask the worker to stop the control script and exit; kill it if it does not."""
        proc, conn = self._proc, self._conn
        if proc is None or conn is None:
            return
        async with self._lock:
            try:
                conn.send(None)
                await asyncio.to_thread(proc.wait, timeout)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass
        self.kill()

    def kill(self) -> None:
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if conn is not None:
            conn.close()
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()

    async def _recv(self, timeout: float) -> Any:
        conn = self._conn
        assert conn is not None
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Any] = loop.create_future()

        def readable() -> None:
            if fut.done():
                return
            try:
                fut.set_result(conn.recv())
            except (EOFError, OSError) as e:
                fut.set_exception(ConnectionLost(f"UR {self.host}: driver worker died ({e})"))

        loop.add_reader(conn.fileno(), readable)
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            raise ConnectionLost(f"UR {self.host}: call timed out after {timeout:g} s") from None
        finally:
            loop.remove_reader(conn.fileno())
