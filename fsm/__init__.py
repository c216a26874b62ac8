"""brickwork fsm."""
