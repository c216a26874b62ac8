"""brickwork services."""
