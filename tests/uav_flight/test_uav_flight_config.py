"""The flight config: the example loads, and a UAV config without a fence is refused."""

from pathlib import Path

import msgspec
import pytest

from runtime import ConfigError, Node
from runtime.config import load_config, service_config
from runtime.testing import loopback_config
from services.uav_flight.config import FlightConfig, check
from services.uav_flight.service import FlightService

pytestmark = pytest.mark.timeout(20)
EXAMPLE = Path(__file__).parent / "data" / "flight.toml"


def example() -> FlightConfig:
    cfg = load_config(EXAMPLE)
    return service_config(cfg.service("uav_flight"), FlightConfig, cfg.source)


def test_example_config_loads_and_its_fence_checks():
    fence = check(example())
    assert len(fence.polygon) == 6 and (fence.floor, fence.ceiling) == (0.1, 8.0)
    assert fence.violation(10.0, 10.0, 2.5) is None
    assert fence.violation(30.0, 40.0, 2.5) == "outside polygon"  # the notch of the L


def test_config_without_geofence_is_refused_with_a_message_naming_the_field():
    cfg = msgspec.structs.replace(example(), geofence=[])
    with pytest.raises(
        ConfigError, match=r"uav\.toml: services\.uav_flight\.geofence: no geofence polygon"
    ):
        check(cfg, "uav.toml")


@pytest.mark.parametrize("field", ["altitude_floor", "altitude_ceiling"])
def test_config_without_altitude_limits_is_refused(field):
    cfg = msgspec.structs.replace(example(), **{field: None})
    with pytest.raises(ConfigError, match=f"services.uav_flight.{field}: no altitude limit"):
        check(cfg)


def test_defaults_alone_are_refused():
    with pytest.raises(ConfigError, match="geofence"):
        check(FlightConfig())


@pytest.mark.parametrize(
    "change, message",
    [
        ({"geofence": [[0, 0], [10, 10], [10, 0], [0, 10]]}, "crosses itself"),
        ({"altitude_floor": 9.0}, "below the ceiling"),
        ({"takeoff_altitude": 12.0}, "takeoff_altitude"),
        ({"setpoint_hz": 10.0}, "setpoint_hz"),
    ],
)
def test_unusable_values_are_refused(change, message):
    with pytest.raises(ConfigError, match=message):
        check(msgspec.structs.replace(example(), **change))


def test_service_refuses_to_start_without_geofence_before_touching_the_link():
    import asyncio

    async def main() -> None:
        async with Node.open(loopback_config(), name="uav_flight") as node:
            svc = FlightService(node, FlightConfig(mavlink="udpin://127.0.0.43:14690"))
            with pytest.raises(ConfigError, match="geofence"):
                await svc.setup()
            assert svc.driver is None  # never connected
            await svc.shutdown()

    asyncio.run(main())
