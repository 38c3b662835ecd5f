"""The main job: everything zmc-gait does, end to end, on one robot (``zmc-gait run``).

compare the three trajectories → plot the paper's figures → generate the
quintic trot program → replay it on the simulated ZMC432 and validate every
tick → walk it in MuJoCo.  Each stage writes its files into one output folder
(atomically) and reports one line; the job passes only when every check does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from codegen.analysis import metrics, physics, plots
from codegen.program.bundle import write_bundle
from codegen.fileio import atomic_write, atomic_write_many
from codegen.motion.gait import default_duty, get_gait
from codegen.program.render import generate
from codegen.model.robot import Robot
from codegen.motion.trajectory import TrajectoryParams
from hil import sim
from hil.plots import save_sim_plot

#: Figures written by the job (the paper's families).
JOB_FIGURES = ("paths", "displacement", "velocity", "acceleration", "joints", "joint-velocity", "motors")


@dataclass(frozen=True)
class Stage:
    """One stage of the job: its name, whether it passed, one line of detail, the files it wrote."""

    name: str
    passed: bool
    detail: str
    files: tuple[Path, ...] = ()


@dataclass
class JobResult:
    """All stages of one job, in order."""

    stages: list[Stage] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.stages)

    def summary(self) -> str:
        width = max(len(s.name) for s in self.stages)
        lines = [f"{'stage':<{width}}  result  detail"]
        lines += [f"{s.name:<{width}}  {'PASS' if s.passed else 'FAIL':<6}  {s.detail}" for s in self.stages]
        return "\n".join(lines) + "\n"


def run_job(
    robot: Robot,
    outdir: Path,
    params: TrajectoryParams | None = None,
    *,
    kind: str = "quintic",
    cycles: int = 10,
    physics_seconds: float = 10.0,
    progress: Callable[[str], None] | None = None,
) -> JobResult:
    """Run every stage for ``robot`` into ``outdir``; returns the stages (never raises on a failed check).

    Bad input (an unreachable target, a broken limit) raises the library's
    one-line errors before the stage that needs it writes anything.
    """
    say = progress or (lambda _line: None)
    outdir = Path(outdir)
    trot = get_gait("trot")
    p = params or TrajectoryParams(h1=robot.leg.h1, duty=default_duty(robot, trot))
    result = JobResult()

    # every pure result first, so bad input stops the job before any file is written
    say("compare: metrics of quintic, cycloid and cubic")
    ms = metrics.compare_all(p)
    say(f"generate: {kind} trot program, {cycles} cycles")
    prog = generate(robot, kind, p, trot, template="trot", cycles=cycles)
    say(f"plot: {len(JOB_FIGURES)} figures")
    figs = {outdir / f"fig-{name}.png": plots.render_figure(name, p, robot, "png", kind=kind, gait=trot)
            for name in JOB_FIGURES}

    files = {outdir / "compare.txt": metrics.format_table(ms), outdir / "compare.json": metrics.to_json(ms)}
    atomic_write_many({**files, **figs})
    gen_files = write_bundle(outdir / "trot.bas", prog.bas, prog.csv, prog.manifest_json).files()
    by = {m.trajectory: m for m in ms}
    ordering = by["quintic"].envelope_area > by["cycloid"].envelope_area > by["cubic"].envelope_area
    result.stages.append(Stage(
        "compare", True,
        f"envelope quintic {by['quintic'].envelope_area:.0f} / cycloid {by['cycloid'].envelope_area:.0f} / "
        f"cubic {by['cubic'].envelope_area:.0f} mm^2 ({'paper order' if ordering else 'NOT the paper order'}); "
        f"lift-off |ax| cubic {by['cubic'].liftoff_accel_x:.0f} mm/s^2",
        tuple(files)))
    result.stages.append(Stage("plot", True, f"{len(figs)} PNG figures in {outdir}", tuple(figs)))
    result.stages.append(Stage(
        "generate", True,
        f"{prog.table.rows} rows x {len(prog.table.axes)} axes, {len(prog.bas.encode())} bytes, "
        f"sha256 {prog.table.sha256[:12]}",
        tuple(gen_files)))

    say("hil sim: replay on the simulated ZMC432, validate every tick")
    bas = outdir / "trot.bas"
    replay = sim.simulate_program(bas, robot=robot, full_trace=True)  # (plotted: every tick)
    report_path, plot_path = outdir / "trot.report.json", outdir / "trot.replay.png"
    atomic_write(report_path, sim.report_json(replay))
    save_sim_plot(replay, plot_path)
    failed = [c.name for c in replay.report.failures]
    result.stages.append(Stage(
        "hil sim", replay.report.passed,
        f"{len(replay.report.checks)} checks, {len(failed)} failed"
        + (f": {', '.join(failed)}" if failed else f"; {replay.trace.ticks.size} ticks replayed"),
        (report_path, plot_path)))

    say(f"physics: MuJoCo walk of the three trajectories, {physics_seconds:g} s each")
    walks = physics.run_physics_many(robot, ["quintic", "cycloid", "cubic"], p, trot, physics_seconds,
                                     progress=say)
    phys_files = {outdir / "physics.txt": physics.format_table(walks, p), outdir / "physics.json": physics.results_json(walks)}
    atomic_write_many(phys_files)
    physics.save_physics_figure(walks, outdir / "physics.png")
    # the gait-validity gate (issue 19): every walk must walk as planned, not only stay upright
    as_planned = all(w.valid for w in walks)
    result.stages.append(Stage(
        "physics", as_planned,
        "; ".join(f"{w.trajectory} {w.displacement_mm:.0f} mm (no slip {w.predicted_no_slip_mm:.0f}), "
                  f"total slip {w.total_slip_mm_per_step:.1f} mm/step"
                  + ("" if w.valid else f", DOES NOT WALK AS PLANNED ({'; '.join(w.invalid_reasons)})")
                  for w in walks),
        (*phys_files, outdir / "physics.png")))
    return result
