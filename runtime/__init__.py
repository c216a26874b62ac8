"""brickwork runtime: the handful of names a service author needs.

from runtime import Node, Service, Message, Policy
"""

from . import keys
from .clock import Clock, SimClock
from .config import ConfigError, RuntimeConfig, load_config
from .errors import (
    BrickworkError,
    DecodeError,
    DeviceError,
    RemoteError,
    RpcTimeout,
    ServiceError,
)
from .messages import Message, Time
from .node import Node, Publisher
from .service import Service
from .subscription import Policy, Subscription, SubscriptionClosed

__all__ = [
    "BrickworkError",
    "Clock",
    "ConfigError",
    "DecodeError",
    "DeviceError",
    "Message",
    "Node",
    "Policy",
    "Publisher",
    "RemoteError",
    "RpcTimeout",
    "RuntimeConfig",
    "Service",
    "ServiceError",
    "SimClock",
    "Subscription",
    "SubscriptionClosed",
    "Time",
    "keys",
    "load_config",
]
