"""Simulated actuators: the real arm, base, storage and flight services on stand-in hardware
that moves the simulated world (its RPCs under `bw/sim/world/rpc/`), on the node's clock.

Each sim service subclasses the real one and replaces only its hardware (the driver seam:
`make_driver` or `open_hardware`), so keys, message types, request checks and error kinds
are the real service's own.
"""
