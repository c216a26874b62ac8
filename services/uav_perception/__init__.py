"""UAV perception: gripper marker, white-patch brick detection with PnP, wall from depth.

Stages (pure cores): `gripper_marker`, `patches`, `contours` + `bricks` (+ `ippe`),
`wall_lines` + `wall`; `pipeline` puts the brick stages together per camera; `service`
is the thin Zenoh wrapper; `draw` makes the pictures.
"""
