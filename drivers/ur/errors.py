"""Typed errors of the UR arm driver; each message says what happened and on which controller."""

from __future__ import annotations

from runtime.errors import DeviceError


class UrError(DeviceError):
    """Base of every UR driver error."""


class ConnectionLost(UrError):
    """The controller does not answer (cannot connect, closed the socket, or a call hung)."""


class ProtectiveStop(UrError):
    """The controller is in a protective stop; the arm stopped where it was."""


class EmergencyStop(UrError):
    """The controller reports an emergency stop; a person must release it."""


class MoveFailed(UrError):
    """The controller refused or did not finish a motion (not a safety stop)."""


class Unreachable(UrError):
    """A requested pose has no joint solution, or a joint target is outside the limits."""
