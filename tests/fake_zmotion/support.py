"""Test support for the fake libzmotion.so: build it with the system compiler, serve it.

``build_fake(dir)`` compiles ``fake_zmotion.c`` with ``cc -shared -fPIC`` (None when no compiler
is installed: the tests then skip, saying so). ``serve(...)`` starts the door
(:class:`hil.link.zmotion_door.ZmotionDoor`) on a loopback port in front of a simulated
controller; point the fake at it with ``ZMOTION_FAKE_ADDR=door.address``.
``c1_program(dir)`` writes a generated program bundle (it follows contract C1: start banner,
start flag).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
from pathlib import Path
from typing import Iterator

SOURCE = Path(__file__).with_name("fake_zmotion.c")


def compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc``/``clang``), or None."""
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def compile_shared(source: Path, out: Path, defines: tuple[str, ...] = ()) -> Path | None:
    """Compile the C file ``source`` into the shared library ``out`` (``cc -shared -fPIC -O1 -Wall``,
    each of ``defines`` as ``-D``); returns ``out``, or None without a compiler."""
    cc = compiler()
    if cc is None:
        return None
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-Wall", *(f"-D{d}" for d in defines),
                    "-o", str(out), str(source)], check=True, capture_output=True, text=True, timeout=120)
    return out


def build_fake(dest: Path) -> Path | None:
    """Compile the fake into ``dest/libzmotion.so``; None without a compiler."""
    return compile_shared(SOURCE, Path(dest) / "libzmotion.so")


@contextlib.contextmanager
def serve(faults: str | None = None, *, robot=None, missing_drives=(), ms_per_call: float = 1.0,
          server=None) -> Iterator["object"]:
    """A running door in front of a fresh simulated controller for ``robot`` (default robot)."""
    from codegen.model.robot import default_robot
    from hil.controller import controller_for
    from hil.link.server import LinkServer
    from hil.link.zmotion_door import DoorFaults, ZmotionDoor

    if server is None:
        robot = robot or default_robot()
        ctl = controller_for(robot, missing_drives=tuple(missing_drives))
        server = LinkServer(ctl)
    door = ZmotionDoor(server, ms_per_call=ms_per_call, faults=DoorFaults.parse(faults))
    door.start()
    try:
        yield door
    finally:
        door.stop()


def c1_program(dest: Path, name: str = "trot", cycles: int = 1, template: str = "trot", dt: float = 0.01) -> Path:
    """Write NAME.bas/.pulses.csv/.manifest.json following contract C1; returns the .bas path."""
    from codegen.motion.gait import get_gait
    from codegen.program.render import generate
    from codegen.model.robot import default_robot
    from codegen.motion.trajectory import TrajectoryParams

    robot = default_robot()
    g = generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                 template=template, cycles=cycles, dt=dt)
    path = Path(dest) / f"{name}.bas"
    path.write_bytes(g.bas.encode("utf-8"))
    (Path(dest) / f"{name}.pulses.csv").write_text(g.table.to_csv(), encoding="utf-8")
    (Path(dest) / f"{name}.manifest.json").write_text(json.dumps(g.manifest, indent=1), encoding="utf-8")
    return path
