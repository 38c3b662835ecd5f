"""Pulse tables and the ZMC432 programs that play them: pulses, rendering, the start banner, the bundle of a program's three files, the player's Modbus map."""
