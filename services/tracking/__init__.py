"""Multi-hypothesis tracking of bricks in the world frame (filterpy Kalman filters)."""
