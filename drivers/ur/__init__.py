"""UR10e arm + magnet gripper: the ur-rtde driver (`driver.UrDriver`) and its fake controller peer.

Kept import-free so `brickwork peer ur` and the CLI plugin load without numpy or ur-rtde.
"""
