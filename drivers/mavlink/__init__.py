"""MAVLink flight: the MAVSDK client driver and the autopilot peer built from MAVSDK servers."""
