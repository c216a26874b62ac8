"""UAV flight: the MAVSDK flight driver behind a geofence and the cone of descent."""
