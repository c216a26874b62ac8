"""brickwork runtime."""
