"""The serial link: the tool's own upload protocol (ZGL/1), the simulated controller on real
transports (pty, TCP, ``zmcsim://``), and the Modbus RTU path for a real ZMC432.

Importing this package registers the ``zmcsim://`` pyserial URL handler.
"""

from __future__ import annotations

import serial

if "hil.link" not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append("hil.link")

__all__ = ["upload", "UploadResult", "LinkClient"]


def __getattr__(name: str):
    if name in ("upload", "UploadResult", "LinkClient"):
        from . import client
        return getattr(client, name)
    raise AttributeError(name)
