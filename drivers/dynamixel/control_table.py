"""Control tables of the two Dynamixel PRO "-R" models on the UGV.

Addresses and units were checked against two ROBOTIS sources, which agree:
- ROBOTIS-Framework `robotis_device/devices/dynamixel/H54-200-S500-R.device` (control table
  rows 562 torque_enable, 596 goal_position, 600 goal_velocity, 611 present_position,
  892 hardware_error_status; position limits +-250950 there, +-250961 below);
- dynamixel-workbench-toolbox `dynamixel_item.cpp`, tables `items_PRO` (L42-10-S300-R:
  0.114 rev/min per velocity unit, -2048..2048 per turn) and `items_EXTPRO` (H54-200-S500-R:
  0.00199234 rev/min per unit, +-250961 = half a turn), and model numbers 54024 / 35072.
The PRO+ "-RA" firmware moves these registers (Torque Enable 512, Goal Position 564, ...):
a servo that answers ping with 54025 is refused by the driver's model check for that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

MODEL_NUMBER: Final = 0  # 2 bytes
FIRMWARE_VERSION: Final = 6
ID: Final = 7
OPERATING_MODE: Final = 11
VELOCITY_LIMIT: Final = 32  # 4 bytes, EEPROM
MAX_POSITION_LIMIT: Final = 36  # 4, signed
MIN_POSITION_LIMIT: Final = 40  # 4, signed
TORQUE_ENABLE: Final = 562  # 1
LED_RED: Final = 563
GOAL_POSITION: Final = 596  # 4, signed
GOAL_VELOCITY: Final = 600  # 4, signed
GOAL_TORQUE: Final = 604  # 2
GOAL_ACCELERATION: Final = 606  # 4
MOVING: Final = 610  # 1
PRESENT_POSITION: Final = 611  # 4, signed
PRESENT_VELOCITY: Final = 615  # 4, signed
PRESENT_CURRENT: Final = 621  # 2
PRESENT_VOLTAGE: Final = 623  # 2
PRESENT_TEMPERATURE: Final = 625  # 1
STATUS_RETURN_LEVEL: Final = 891
HARDWARE_ERROR: Final = 892  # 1 (2 in ROBOTIS-Framework; the high byte is always 0)
TABLE_SIZE: Final = 894

# Hardware Error Status bits (PRO e-Manual).
HW_INPUT_VOLTAGE: Final = 0x01
HW_OVERHEATING: Final = 0x04
HW_MOTOR_ENCODER: Final = 0x08
HW_ELECTRICAL_SHOCK: Final = 0x10
HW_OVERLOAD: Final = 0x20
HW_BITS: Final = {
    HW_INPUT_VOLTAGE: "input voltage",
    HW_OVERHEATING: "overheating",
    HW_MOTOR_ENCODER: "motor encoder",
    HW_ELECTRICAL_SHOCK: "electrical shock",
    HW_OVERLOAD: "overload",
}

MODE_VELOCITY: Final = 1
MODE_POSITION: Final = 3


@dataclass(frozen=True)
class Model:
    """What the driver and the emulator need to know about one servo model."""

    name: str
    number: int
    pulses_per_rev: int
    min_position: int
    max_position: int
    rpm_per_unit: float  # Goal/Present Velocity unit in rev/min
    default_velocity_limit: int  # raw units

    def rad_to_pulses(self, rad: float) -> int:
        return round(rad * self.pulses_per_rev / (2 * math.pi))

    def pulses_to_rad(self, pulses: int) -> float:
        return pulses * 2 * math.pi / self.pulses_per_rev

    def rad_s_to_units(self, rad_s: float) -> int:
        return round(rad_s * 60.0 / (2 * math.pi) / self.rpm_per_unit)

    def units_to_rad_s(self, units: int) -> float:
        return units * self.rpm_per_unit * 2 * math.pi / 60.0

    def pulses_per_second(self, units: int) -> float:
        return units * self.rpm_per_unit / 60.0 * self.pulses_per_rev

    def describe_hardware_error(self, bits: int) -> str:
        names = [name for bit, name in HW_BITS.items() if bits & bit]
        return ", ".join(names) or f"0x{bits:02x}"


H54_200_S500_R: Final = Model(
    name="H54-200-S500-R",
    number=54024,
    pulses_per_rev=501923,
    min_position=-250961,
    max_position=250961,
    rpm_per_unit=0.00199234,
    default_velocity_limit=17000,  # about 33.9 rpm, the e-Manual's no-load speed
)
L42_10_S300_R: Final = Model(
    name="L42-10-S300-R",
    number=35072,
    pulses_per_rev=4096,
    min_position=-2048,
    max_position=2048,
    rpm_per_unit=0.114,
    default_velocity_limit=1023,  # about 117 rpm
)
MODELS: Final = {m.number: m for m in (H54_200_S500_R, L42_10_S300_R)}
MODELS_BY_NAME: Final = {m.name: m for m in (H54_200_S500_R, L42_10_S300_R)}
