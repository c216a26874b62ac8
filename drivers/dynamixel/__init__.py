"""Dynamixel Protocol 2.0 servos: driver on dynamixel-sdk and a pty emulator as its peer."""
