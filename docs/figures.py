"""Every figure in the docs that the code can produce, produced here and written into the pages.

A page marks a figure with a pair of HTML comments; everything between them is this script's::

    <!-- figure: compare -->
    ```
    ... (written by docs/figures.py) ...
    ```
    <!-- /figure -->

Run from the repository root (one command; the lead reruns it after the physics changes)::

    python docs/figures.py            # regenerate the data and images, rewrite every figure
    python docs/figures.py --check    # exit 1 and name the figures that differ (writes nothing)
    python docs/figures.py --cheap    # only the cheap figures (what the fast test checks)

Cheap figures (well under a second each: metrics, a dry run, a replay) are checked by
``tests/test_docs.py`` on every test run; the expensive ones (MuJoCo walks, the tracker example,
whose CSV is itself made from a walk) by ``tests/test_docs_figures_slow.py``. A full run also
regenerates that CSV and the images in docs/img (:func:`make_data`).
Every figure is the output of a documented command, or (``motor-ranges``) a stated
computation, so a reader can reproduce it.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run as a script from anywhere: the checkout's packages first
    sys.path.insert(0, str(ROOT))

#: ``<!-- figure: NAME -->`` ... ``<!-- /figure -->`` (the body is replaced whole).
MARKER = re.compile(r"(<!-- figure: (?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /figure -->)", re.S)


def run_cli(*args: str, cwd: Path | None = None) -> str:
    """stdout of ``zmc-gait ARGS`` run in-process (exit 0 required; 1 allowed for ``track``)."""
    import os

    from click.testing import CliRunner

    import cli

    old = Path.cwd()
    os.chdir(cwd or ROOT)
    try:
        res = CliRunner().invoke(cli.main, list(args), prog_name="zmc-gait", catch_exceptions=False)
    finally:
        os.chdir(old)
    if res.exit_code != 0:
        raise RuntimeError(f"zmc-gait {' '.join(args)} exited {res.exit_code}: {res.output[-500:]}")
    return res.stdout


def _block(command: str, output: str) -> str:
    """A fenced block: the command line, then what it printed."""
    return f"```\n$ {command}\n{output.rstrip()}\n```\n"


def fig_compare() -> str:
    return _block("zmc-gait compare", run_cli("compare"))


def fig_dry_run() -> str:
    return _block("zmc-gait generate --dry-run", run_cli("generate", "--dry-run"))


def fig_motor_ranges() -> str:
    """The left-hind crank angles of the paper's quintic (unplaced, as math.md's reference)."""
    import numpy as np

    from codegen.motion.kinematics import solve_leg
    from codegen.model.robot import default_robot
    from codegen.motion.trajectory import TrajectoryParams, make

    robot = default_robot()
    s = make("quintic", TrajectoryParams(h1=robot.leg.h1)).sample(np.linspace(0.0, 1.0, 10001))
    sol = solve_leg(robot, robot.leg_by_name("LH"), s.x, s.y, s.t)
    th, tk = np.degrees(sol.motor_hip), np.degrees(sol.motor_knee)
    return (f"| crank | min | max |\n|---|---|---|\n"
            f"| thigh motor θh | {th.min():.1f}° | {th.max():.1f}° |\n"
            f"| shank motor θk | {tk.min():.1f}° | {tk.max():.1f}° |\n")


def fig_hil_sim() -> str:
    with tempfile.TemporaryDirectory() as tmp:
        run_cli("generate", "-o", "out/trot.bas", cwd=Path(tmp))
        return _block("zmc-gait hil sim out/trot.bas", run_cli("hil", "sim", "out/trot.bas", cwd=Path(tmp)))


def fig_physics() -> str:
    """The walk's main table (the per-leg figures and the assumptions follow it in the full output)."""
    table = run_cli("physics", "--trajectory", "all").split("\n\n", 1)[0]
    return _block("zmc-gait physics --trajectory all     # the first table of its output", table)


def fig_track_example() -> str:
    """``track`` on the committed docs/track-example.csv (see :func:`make_data` for the CSV)."""
    with tempfile.TemporaryDirectory() as tmp:
        run_cli("generate", "--trajectory", "quintic", "-o", "out/trot.bas", cwd=Path(tmp))
        out = run_cli("track", "out/trot.bas", str(ROOT / "docs" / "track-example.csv"), cwd=Path(tmp))
    return _block("zmc-gait track out/trot.bas docs/track-example.csv", out)


def make_track_example(out: Path) -> None:
    """docs/track-example.csv and its truth from today's walk (docs/track_example.py) into ``out``."""
    import contextlib
    import importlib.util
    import io

    spec = importlib.util.spec_from_file_location("track_example", ROOT / "docs" / "track_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    with contextlib.redirect_stdout(io.StringIO()):
        mod.main(out)


#: The images in docs/img and the commands that draw them (run in a scratch directory that holds
#: the generated out/trot.bas; {img} is docs/img, {csv} the tracker example).
IMAGES = (
    ("plot", "--figure", "paths", "-o", "{img}/paths.png"),
    ("plot", "--figure", "acceleration", "-o", "{img}/acceleration.png"),
    ("plot", "--figure", "motors", "-o", "{img}/motors.png"),
    ("hil", "sim", "out/trot.bas", "--plot", "{img}/replay.png"),
    ("physics", "--trajectory", "all", "--plot", "{img}/physics.png"),
    ("track", "out/trot.bas", "{csv}", "--plot", "{img}/track.png"),
)


def make_data() -> None:
    """Regenerate the data the figures read and the images: the tracker example, docs/img/*.png."""
    make_track_example(ROOT / "docs")
    img, csv = ROOT / "docs" / "img", ROOT / "docs" / "track-example.csv"
    with tempfile.TemporaryDirectory() as tmp:
        run_cli("generate", "--trajectory", "quintic", "-o", "out/trot.bas", cwd=Path(tmp))
        for args in IMAGES:
            run_cli(*(a.format(img=img, csv=csv) for a in args), cwd=Path(tmp))


@dataclass(frozen=True)
class Figure:
    name: str
    make: Callable[[], str]
    cheap: bool


FIGURES = {f.name: f for f in (
    Figure("compare", fig_compare, True),
    Figure("dry-run", fig_dry_run, True),
    Figure("motor-ranges", fig_motor_ranges, True),
    Figure("hil-sim", fig_hil_sim, True),
    Figure("physics", fig_physics, False),
    Figure("track-example", fig_track_example, False),
)}


def pages() -> list[Path]:
    """The pages that may hold figures: README.md and docs/*.md."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def used() -> dict[str, list[Path]]:
    """Figure name -> the pages that mark it."""
    out: dict[str, list[Path]] = {}
    for p in pages():
        for m in MARKER.finditer(p.read_text(encoding="utf-8")):
            out.setdefault(m["name"], []).append(p)
    return out


def render(names: set[str]) -> dict[str, str]:
    """The text of each named figure (each made once)."""
    unknown = names - FIGURES.keys()
    if unknown:
        raise SystemExit(f"docs/figures.py: unknown figure(s) {', '.join(sorted(unknown))}; known: {', '.join(FIGURES)}")
    return {n: FIGURES[n].make() for n in sorted(names)}


def fill(text: str, bodies: dict[str, str]) -> str:
    """``text`` with the body of every marked figure in ``bodies`` replaced."""
    return MARKER.sub(lambda m: m.group(1) + bodies[m["name"]] + m.group(4) if m["name"] in bodies else m.group(0),
                      text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 naming the stale figures")
    ap.add_argument("--cheap", action="store_true", help="only the cheap figures (and no data or images)")
    args = ap.parse_args(argv)
    if not (args.check or args.cheap):
        make_data()
    where = used()
    names = {n for n in where if n in FIGURES and (FIGURES[n].cheap or not args.cheap)}
    bodies = render(names | (set(where) - FIGURES.keys()))
    stale = []
    for p in pages():
        old = p.read_text(encoding="utf-8")
        new = fill(old, bodies)
        if new != old:
            stale.append(p.relative_to(ROOT))
            if not args.check:
                p.write_text(new, encoding="utf-8")
    verb = "stale" if args.check else "rewrote"
    print(f"docs/figures.py: {len(names)} figure(s); {verb}: {', '.join(map(str, stale)) or 'none'}", file=sys.stderr)
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
