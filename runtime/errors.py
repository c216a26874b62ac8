"""The runtime's error tree, named for what happened.

Every error a user can cause carries a one-line message that says what and where, and an
exit code for the command line. Nothing here prints; the CLI does.
"""

from __future__ import annotations


class BrickworkError(Exception):
    """Base of every error brickwork raises on purpose. `exit_code` is what the CLI exits with."""

    exit_code: int = 1


class ConfigError(BrickworkError):
    """A config file or value is wrong: `file: section.field: expected …, got …`."""

    exit_code = 2


class DecodeError(BrickworkError):
    """A sample or reply could not be decoded into the expected message type."""


class RemoteError(BrickworkError):
    """An RPC handler raised; carries the remote exception's type name and message."""

    def __init__(self, key: str, kind: str, message: str) -> None:
        super().__init__(f"{key}: remote {kind}: {message}")
        self.key = key
        self.kind = kind
        self.remote_message = message


class RpcTimeout(BrickworkError):
    """No reply arrived within the timeout (or nobody serves the key)."""

    def __init__(self, key: str, timeout: float, nobody: bool = False) -> None:
        if nobody:
            super().__init__(f"{key}: no service answered (is it running?)")
        else:
            super().__init__(f"{key}: no reply within {timeout:g} s (is the service running?)")
        self.key = key
        self.timeout = timeout


class DeviceError(BrickworkError):
    """Base of the drivers' typed device errors (no reply, CRC error, protective stop, …)."""


class ServiceError(BrickworkError):
    """A service could not be found, loaded or set up."""
