"""zmc-gait's own binding of Zmotion's PC library and the upload pipeline built on it.

``session``: the library in a supervised child process (every call with a deadline enforced
by zmc-gait; a crash, an ``exit()`` or a hang is a named failed step). ``worker`` / ``wire``:
the child's side and the framing. ``binding``: the small typed ctypes binding, used only in the
child (library discovery, exact ``ZMC_*`` signatures, the library's rules, errors with the
library's code and text). ``packing``: the short folder and the 25-byte name the library needs.
``upload``: parse, check ``?*max``, download as ``ZAux_BasDown``, check the state, the start
banner and the TABLE, then release. ``doctor``: can this library upload this program (offline).
``hil.link.watch`` samples DPOS during the run (through the library or plain Modbus).
"""
