"""Shared plumbing of the two mission machines.

A machine is a data table (groups of leaf states and `(trigger, source, dest)` rows) run by
transitions' HierarchicalAsyncMachine with `queued=True` (unqueued, a second trigger would
cancel a running on_enter) and one machine per model (issue #735). Entering a leaf state:

1. commits the new state, the context and every staged brick change in ONE transaction,
2. publishes the state on `bw/<robot>/fsm/state`,
3. starts the state's action (`act_<leaf>`) as a task; the event it returns is the next trigger.

On start the last committed state is restored without running its on_enter (no side effect
is replayed) and the `restart` trigger sends the machine through its recovery states, which
re-perceive what a kill or an MBZIRC reset may have changed.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import replace
from typing import Any, ClassVar

from transitions.extensions.asyncio import HierarchicalAsyncMachine, NestedAsyncState

from fsm.bricks import Brick, Status
from fsm.interfaces import MachineState
from fsm.link import Link
from fsm.store import MissionStore, StoreError
from runtime import BrickworkError, RemoteError, RpcTimeout

# transitions logs every transition at INFO; the machine publishes and logs its own
logging.getLogger("transitions").setLevel(logging.WARNING)

SEP = "."  # nested-state separator: manipulation.grip (leaf names themselves hold "_")
Row = tuple[str, str | list[str], str]


class _State(NestedAsyncState):
    separator = SEP


class _Machine(HierarchicalAsyncMachine):
    state_cls = _State


def nested_states(groups: dict[str, list[str]]) -> list[dict[str, Any]]:
    """`{"": [top leaves], "group": [leaves]}` -> transitions' nested state dicts."""
    out: list[dict[str, Any]] = []
    for group, leaves in groups.items():
        children = [{"name": leaf, "on_enter": "_enter"} for leaf in leaves]
        if group:
            out.append({"name": group, "children": children})
        else:
            out.extend(children)
    return out


def leaf_names(groups: dict[str, list[str]]) -> dict[str, str]:
    """Full nested name -> leaf name (which names the action method `act_<leaf>`)."""
    return {
        (f"{g}{SEP}{leaf}" if g else leaf): leaf for g, leaves in groups.items() for leaf in leaves
    }


class MachineFailed(BrickworkError):
    """The machine cannot go on (a service never answers, or a bug in the table)."""

    exit_code = 4


class MissionMachine:
    robot: ClassVar[str] = ""
    GROUPS: ClassVar[dict[str, list[str]]] = {}
    TRANSITIONS: ClassVar[list[Row]] = []
    TERMINAL: ClassVar[tuple[str, ...]] = ("done", "failed")
    RETRY_S: ClassVar[float] = 0.02  # a service not answering yet (a peer still meshing)
    RETRY_FOR_S: ClassVar[float] = 15.0

    state: str  # set by transitions

    def __init__(
        self,
        store: MissionStore,
        link: Link,
        *,
        publish: Callable[[MachineState], None] | None = None,
        on_enter: Callable[[str], None] | None = None,
        log: logging.Logger | None = None,
    ) -> None:
        self.store = store
        self.link = link
        self.publish = publish
        self.on_enter_hook = on_enter
        self.log = log or logging.getLogger(f"{self.robot}.fsm")
        self.bricks: dict[int, Brick] = {b.id: b for b in store.bricks()}
        self._staged: dict[int, Brick] = {}
        rec = store.load()
        self.restored = rec
        self.ctx: dict[str, Any] = rec.ctx if rec else self.initial_ctx()
        names = self._leaves = leaf_names(self.GROUPS)
        initial = rec.state if rec else "idle"
        if initial not in names:
            raise StoreError(
                f"mission store {store.path}: state {initial!r} is unknown to the {self.robot} machine"
            )
        self.machine = _Machine(
            model=self,
            states=nested_states(self.GROUPS),
            transitions=[{"trigger": t, "source": s, "dest": d} for t, s, d in self.TRANSITIONS],
            initial=initial,  # restoring this way runs no on_enter
            queued=True,
            auto_transitions=False,
            send_event=True,
        )
        self._finished = asyncio.Event()
        self._fatal: BaseException | None = None
        self._task: asyncio.Task[None] | None = None
        self.seq = rec.seq if rec else 0
        self._last = initial

    # ---- for subclasses ------------------------------------------------------------------
    def initial_ctx(self) -> dict[str, Any]:
        return {"counters": {}}

    def fault_event(self, state: str, exc: RemoteError) -> str | None:
        """The event an RPC failure of this kind leads to, or None to stop the mission."""
        return None

    # ---- brick changes -------------------------------------------------------------------
    def put(self, brick: Brick) -> Brick:
        """Stage a brick change; it is committed with the next state."""
        self.bricks[brick.id] = brick
        self._staged[brick.id] = brick
        return brick

    def update(self, brick_id: int, **changes: Any) -> Brick:
        return self.put(replace(self.bricks[brick_id], **changes))

    def new_brick(self, **fields: Any) -> Brick:
        next_id = max(self.bricks, default=0) + 1
        return self.put(Brick(id=next_id, **fields))

    def count(self, name: str, n: int = 1) -> int:
        c = self.ctx.setdefault("counters", {})
        c[name] = c.get(name, 0) + n
        return c[name]

    def mark_target_held(self) -> None:
        """The gripper's switch says the target brick is held: record it and count the pick."""
        self.update(self.ctx["target"]["brick"], status=Status.HELD, pose_source="gripper")
        self.count("picks")

    # ---- running -------------------------------------------------------------------------
    async def run(self) -> str:
        """Run until a terminal state; returns it. Raises StoreError/MachineFailed."""
        if self.restored is None:
            await self.trigger("start")
        elif self.state in self.TERMINAL:
            return self.state
        else:
            self.count("restarts")
            await self.trigger("restart")
        await self._finished.wait()
        if self._task is not None and not self._task.done():
            self._task.cancel()
        if self._fatal is not None:
            raise self._fatal
        return self.state

    async def _enter(self, event: Any) -> None:
        state = self.state
        source, self._last = self._last, state  # the leaf it left ("*" rows know no leaf)
        name = event.event.name
        try:
            self.seq = self.store.commit(
                state=state,
                action=None if state in self.TERMINAL else state,
                ctx=self.ctx,
                bricks=list(self._staged.values()),
                source=source,
                event=name,
                t=self.link.now(),
            )
        except StoreError as exc:
            self._stop(exc)
            return
        self._staged.clear()
        if self.publish is not None:
            self.publish(MachineState(robot=self.robot, state=state, source=source, event=name,
                                      seq=self.seq, stamp=self.link.now()))  # fmt: skip
        if self.on_enter_hook is not None:
            self.on_enter_hook(state)
        if state in self.TERMINAL:
            self._finished.set()
            return
        self._task = asyncio.get_running_loop().create_task(self._act(state), name=state)

    def _stop(self, exc: BaseException) -> None:
        self._fatal = exc
        self._finished.set()

    async def _act(self, state: str) -> None:
        action = getattr(self, "act_" + self._leaves[state])
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while True:
            waited = loop.time() - t0
            try:
                event = await action()
                break
            except RpcTimeout as exc:
                if waited >= self.RETRY_FOR_S:
                    self._stop(MachineFailed(f"{self.robot} machine in {state}: {exc}"))
                    return
            except RemoteError as exc:
                if exc.kind == "NotServed" and waited < self.RETRY_FOR_S:
                    pass
                else:
                    event = self.fault_event(state, exc)
                    if event is None:
                        self._stop(MachineFailed(f"{self.robot} machine in {state}: {exc}"))
                        return
                    break
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # a bug: stop with the state it happened in
                self._stop(
                    MachineFailed(f"{self.robot} machine in {state}: {type(exc).__name__}: {exc}")
                )
                return
            await asyncio.sleep(self.RETRY_S)
        try:
            await self.trigger(event)
        except Exception as exc:
            self._stop(MachineFailed(f"{self.robot} machine in {state}: event {event!r}: {exc}"))
