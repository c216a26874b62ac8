"""brickwork drivers."""
