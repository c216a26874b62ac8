"""Simulated robots on the machines' interfaces, for tests and the kill campaign.

Each world serves the RPCs and topics of `fsm.interfaces`, decides outcomes (failed picks,
protective stops, lost tracks, geofence refusals, low battery...) deterministically from a
seed, and keeps the ground truth of where every brick really is in its own JSON file, so a
campaign can check the mission store against what really happened.
"""
