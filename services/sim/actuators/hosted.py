"""Services of both robots in one process: a node view with another robot in its keys.

A `brickwork up` process has one node, and the node's robot names every key
(`bw/<robot>/...`). The simulated mission runs the UGV's and the UAV's services together,
so a service that belongs to the other robot gets a `RobotView`: the same node (session,
clock, tasks) whose `key()` and `robot` say the other robot.

`OnRobot` does this for any catalogued service, from config:

    [services.tracker]
    use = "services.sim.actuators.hosted:OnRobot"
    service = "tracker"        # a catalogue name (or "package.module:Class")
    robot = "uav"
    gate = 16.0                # ... the service's own fields, checked by its own Config
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

from runtime import ConfigError, Node, Service, keys
from runtime.config import ServiceEntry, service_config
from runtime.service import load_service_class


class RobotView:
    """`node` with `robot` in its keys; everything else is the node's own."""

    def __init__(self, node: Node, robot: str) -> None:
        self._node = node
        self.robot = robot

    def key(self, *parts: str, robot: str | None = None) -> str:
        return keys.join(self._node.namespace, robot or self.robot, *parts)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._node, name)


def on_robot(node: Node, robot: str) -> Node:
    """The node itself when `robot` is "" or already the node's, else a RobotView."""
    if not robot or robot == node.robot:
        return node
    return RobotView(node, robot)  # type: ignore[return-value]


class OnRobot(Service):
    """Runs the service named by `service` with its keys under `robot`."""

    name = "on_robot"
    Config = dict

    def __init__(self, node: Node, config: dict[str, Any]) -> None:
        fields = dict(config)
        source = node.config.source
        robot, service = fields.pop("robot", None), fields.pop("service", None)
        if not isinstance(robot, str) or not robot:
            raise ConfigError(
                f"{source}: services.*.robot: OnRobot needs a robot name, got {robot!r}"
            )
        if not isinstance(service, str) or not service:
            raise ConfigError(
                f"{source}: services.*.service: OnRobot needs a service name, got {service!r}"
            )
        use = service
        if ":" not in service:
            catalogue = {ep.name: ep.value for ep in entry_points(group="brickwork.services")}
            if service not in catalogue:
                raise ConfigError(
                    f"{source}: services.*.service: no service {service!r} in the catalogue"
                )
            use = catalogue[service]
        entry = ServiceEntry(name=service, use=use, fields=fields)
        cls = load_service_class(entry, source)
        self.inner = cls(on_robot(node, robot), service_config(entry, cls.Config, source))
        self.name = self.inner.name  # type: ignore[misc]  # presence under the inner name
        super().__init__(node, config)

    async def setup(self) -> None:
        await self.inner.setup()

    async def run(self) -> None:
        await self.inner.run()

    async def shutdown(self) -> None:
        await self.inner.shutdown()
