"""Hub-motor drives (ODrive): an interface and its simulated implementation."""
