"""pyserial URL handler ``zmcsim://NAME[?options]``: an in-process simulated controller.

pyserial finds it because importing :mod:`hil.link` appends ``"hil.link"`` to
``serial.protocol_handler_packages``; ``serial.serial_for_url("zmcsim://demo")`` then imports
``hil.link.protocol_zmcsim`` and uses :class:`Serial`. Options: see :mod:`hil.link.sim`.
The port's ``baudrate`` is compared with the simulator's ``baud`` (a mismatch garbles bytes).
"""

from __future__ import annotations

import array
import fcntl
import socket
import termios

from serial.serialutil import SerialException
from serial.urlhandler import protocol_socket

from . import sim as _sim


class Serial(protocol_socket.Serial):
    """A serial port whose far end is an in-process simulated ZMC432."""

    def open(self) -> None:
        self.logger = None
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        try:
            self._sim = _sim.from_url(self.portstr)
        except Exception as exc:  # bad URL, unreadable program, controller missing
            raise SerialException(f"could not open port {self.portstr}: {exc}") from None
        try:
            self._socket = self._sim.attach(peer_baud=lambda: self._baudrate)
        except OSError as exc:
            raise SerialException(f"could not open port {self.portstr}: {exc.strerror or exc}") from None
        self._socket.setblocking(False)
        self.is_open = True
        self.reset_input_buffer()

    @property
    def in_waiting(self) -> int:
        """Bytes waiting to be read (FIONREAD on the socket, so readers need not poll byte by byte)."""
        if not self.is_open or self._socket is None:
            return 0
        buf = array.array("i", [0])
        fcntl.ioctl(self._socket.fileno(), termios.FIONREAD, buf)
        return int(buf[0])

    def from_url(self, url: str):  # pragma: no cover - pyserial API
        return _sim.from_url(url)

    def _reconfigure_port(self) -> None:
        pass

    def close(self) -> None:
        if self.is_open:
            if self._socket is not None:
                try:
                    self._socket.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                self._socket.close()
                self._socket = None
            sim = getattr(self, "_sim", None)
            if sim is not None and sim._thread is not None:
                sim._thread.join(timeout=2)
            self.is_open = False
