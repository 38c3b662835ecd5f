"""Click commands of the serial link; the lead attaches them to the shared group in cli.py:

    from hil.link.commands import upload_command, sim_group, serial_command
    main.add_command(upload_command)        # zmc-gait upload
    main.add_command(sim_group)             # zmc-gait sim serve
    hil.add_command(serial_command)         # zmc-gait hil serial   (hil = the shared group)

Command functions parse options and call library functions only. Errors: one line on stderr,
exit code 2 for bad input (unknown or busy port, no reply / wrong baud, program that does not
parse), 1 for a transfer, commit or verification that failed; no traceback.
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Any, Callable

import click

from codegen.errors import ZmcGaitError


def _fail(message: str, code: int) -> None:
    click.echo(f"zmc-gait: error: {message}", err=True)
    sys.exit(code)


def _errors(f: Callable) -> Callable:
    """One line and an exit code for library errors, also when not run under cli.main."""

    @functools.wraps(f)
    def wrapper(*args: Any, **kw: Any) -> Any:
        try:
            return f(*args, **kw)
        except ZmcGaitError as exc:
            _fail(str(exc), exc.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted; an upload commits only when complete, so the controller keeps its "
                  "previous program (run again to resume)", 130)
        except OSError as exc:
            where = f" {exc.filename}" if exc.filename else ""
            _fail(f"cannot access{where}: {exc.strerror or exc}", 2)

    return wrapper


class _Bar:
    """A click progress bar fed by (bytes_done, bytes_total) callbacks, with rate and ETA."""

    def __init__(self, label: str, enabled: bool) -> None:
        # only on a terminal: elsewhere click would print the bare label, a stray stderr line
        self.label, self.enabled = label, enabled and sys.stderr.isatty()
        self.bar: Any = None
        self.done = 0
        self.t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            self.bar = click.progressbar(length=max(total, 1), label=self.label, file=sys.stderr,
                                         show_eta=True, show_percent=True,
                                         item_show_func=lambda _x: self._rate())
            self.bar.__enter__()
            self.t0 = time.monotonic()
        if done > self.done:
            self.bar.update(done - self.done)
            self.done = done

    def _rate(self) -> str:
        dt = time.monotonic() - self.t0
        return f"{self.done / dt / 1024:.1f} KiB/s" if dt > 0 else ""

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


port_option = click.option("--port", "port", required=True, metavar="URL",
                           help="pyserial URL: /dev/pts/N, /dev/ttyUSB0, socket://127.0.0.1:PORT, zmcsim://NAME.")


@click.command("upload")
@click.argument("program", required=False, type=click.Path(dir_okay=False, path_type=Path))
@port_option
@click.option("--baud", type=int, default=None, help="Line rate, baud. Default 115200 (ZGL), 38400 with --modbus (assumed).")
@click.option("--run", "run_after", is_flag=True, help="Start the program after the commit.")
@click.option("--quiet", is_flag=True, help="No progress bar and no summary.")
@click.option("--window", type=click.IntRange(1, 256), default=16, show_default=True,
              help="Frames in flight (1 = stop-and-wait).")
@click.option("--timeout", type=float, default=0.5, show_default=True, help="Reply timeout beyond line time, s.")
@click.option("--retries", type=click.IntRange(0, 100), default=16, show_default=True, help="Resends per frame.")
@click.option("--modbus", is_flag=True, help="Write the pulse table for the resident player over Modbus RTU instead.")
@click.option("--unit", type=click.IntRange(1, 247), default=1, show_default=True, help="Modbus slave address.")
@click.option("--pulses", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Pulse table (.pulses.csv) for --modbus; default NAME.pulses.csv beside PROGRAM.")
@click.option("--cycles", type=click.IntRange(0, 65535), default=1, show_default=True,
              help="Cycles the player plays (--modbus; 0 = until the stop input).")
@_errors
def upload_command(program: Path | None, port: str, baud: int | None, run_after: bool, quiet: bool,
                   window: int, timeout: float, retries: int, modbus: bool, unit: int,
                   pulses: Path | None, cycles: int) -> None:
    """Upload PROGRAM.bas over the ZGL/1 link and commit it (or, with --modbus, a pulse table).

    The controller commits only a complete upload whose SHA-256 matches; a cut or failed
    upload leaves the previous program in place and the next run resumes.
    """
    if modbus:
        from .modbus import DEFAULT_BAUD, load_pulses, upload_table

        if pulses is None:
            if program is None:
                raise click.UsageError("--modbus needs --pulses FILE or PROGRAM (its NAME.pulses.csv)")
            pulses = program.with_name(program.name.removesuffix(".bas") + ".pulses.csv")
        table = load_pulses(pulses)
        bar = _Bar("modbus", not quiet)
        try:
            r = upload_table(table.positions, table.dt_ticks, port, baud=baud or DEFAULT_BAUD, unit=unit,
                             cycles=cycles, progress=bar)
        finally:
            bar.close()
        if not quiet:
            click.echo(f"wrote {r.rows} rows x {r.axes} axes ({r.registers} registers) to unit {unit}, "
                       f"read back equal, start flag set ({r.seconds:.2f} s)")
        return
    if program is None:
        raise click.UsageError("missing PROGRAM")
    from .client import upload

    data = program.read_bytes()
    bar = _Bar("upload", not quiet)
    try:
        r = upload(data, port, baud=baud or 115200, window=window, progress=bar, timeout=timeout,
                   retries=retries, run=run_after, filename=str(program))
    finally:
        bar.close()
    if not quiet:
        resumed = f", resumed at byte {r.resumed_from} (line {r.resumed_line + 1})" if r.resumed_from else ""
        click.echo(f"committed {r.committed[:16]} ({r.bytes} bytes in {r.seconds:.2f} s, "
                   f"{r.rate:.0f} B/s, {r.retries} retries{resumed})" + ("; running" if r.ran else ""))


@click.group("sim")
def sim_group() -> None:
    """The simulated ZMC432 on a real transport."""


@sim_group.command("serve")
@click.option("--pty", "use_pty", is_flag=True, help="Serve on a new pseudo-terminal; prints its device path.")
@click.option("--tcp", "tcp_port", type=click.IntRange(0, 65535), default=None, help="Serve on 127.0.0.1:PORT.")
@click.option("--baud", type=int, default=None, help="Pace bytes at this line rate (10 bits/byte); default unpaced.")
@click.option("--faults", default=None, metavar="SPEC",
              help="drop=P,corrupt=P,duplicate=P,cut-after=N,reset-after=N,regflip=N,seed=S")
@click.option("--speed", type=float, default=1.0, show_default=True, help="Simulated seconds per wall second.")
@click.option("--program", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Commit this program at start.")
@click.option("--run", "run_program", is_flag=True, help="Start --program at once.")
@click.option("--modbus", is_flag=True, help="Run the resident player program (Modbus RTU path); "
              "--program overrides the generated default player.")
@_errors
def sim_serve(use_pty: bool, tcp_port: int | None, baud: int | None, faults: str | None, speed: float,
              program: Path | None, run_program: bool, modbus: bool) -> None:
    """Serve the simulated controller (ZGL/1 and Modbus RTU slave 1) until interrupted."""
    from .faults import FaultConfig
    from .server import LinkServer, PtyServer, TcpServer, default_player

    if use_pty == (tcp_port is not None):
        raise click.UsageError("give exactly one of --pty or --tcp PORT")
    if speed <= 0:
        raise click.UsageError("--speed must be > 0")
    cfg = FaultConfig.parse(faults)
    server = LinkServer(speed=speed, faults=cfg)
    if program is not None:
        server.load_program(program.read_bytes(), run=run_program, autorun=modbus)
    elif modbus:
        server.load_program(default_player(), autorun=True)
    ep = PtyServer(server, baud=baud, faults=cfg) if use_pty else TcpServer(server, port=tcp_port, baud=baud, faults=cfg)
    ep.start()
    where = ep.device if use_pty else f"socket://127.0.0.1:{ep.port}"
    click.echo(where)
    click.echo(f"serving the simulated ZMC432 on {where} (ZGL/1 and Modbus RTU unit 1"
               f"{', baud ' + str(baud) if baud else ', unpaced'}{', faults ' + faults if faults else ''}); "
               "Ctrl-C to stop", err=True)
    sys.stdout.flush()
    try:
        while ep._thread is not None and ep._thread.is_alive():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        ep.stop()
    if ep.error is not None:
        _fail(f"server stopped: {ep.error}", 1)


@click.command("serial")
@click.argument("program", type=click.Path(dir_okay=False, path_type=Path))
@port_option
@click.option("--baud", type=int, default=115200, show_default=True)
@click.option("--pulses", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Pulse table; default NAME.pulses.csv beside PROGRAM.")
@click.option("--seconds", type=float, default=10.0, show_default=True, help="Controller seconds to sample at most.")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--tolerance", type=float, default=0.0, show_default=True,
              help="Allowed difference of a sample from the replay, pulses.")
@click.option("--report", "report_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the report as JSON.")
@click.option("--quiet", is_flag=True)
@_errors
def serial_command(program: Path, port: str, baud: int, pulses: Path | None, seconds: float,
                   robot_file: Path | None, tolerance: float, report_file: Path | None, quiet: bool) -> None:
    """Upload PROGRAM, run it, sample ?*DPOS while it runs and validate against the pulse table."""
    from codegen.errors import ValidationFailed
    from codegen.fileio import atomic_write
    from codegen.robot import load_robot

    from .replay import replay_serial

    robot = load_robot(robot_file) if robot_file else None
    bar = _Bar("upload", not quiet)
    try:
        rep = replay_serial(program, port, pulses=pulses, seconds=seconds, baud=baud, robot=robot,
                            tolerance=tolerance, progress=bar)
    finally:
        bar.close()
    if report_file is not None:
        atomic_write(report_file, rep.to_json())
    if not quiet:
        for c in rep.checks:
            click.echo(f"{'pass' if c.passed else 'FAIL'}  {c.name}: {c.detail}")
        t = rep.timing
        click.echo(f"{t['samples']} samples, ticks {t['first_tick']}..{t['last_tick']}, "
                   f"mean {t['mean_ticks_between_samples'] or 0:.1f} ticks apart; "
                   f"samples aligned by controller tick (tolerance {tolerance:g} pulses)")
    if not rep.passed:
        failed = [c.name for c in rep.checks if not c.passed]
        raise ValidationFailed(f"{len(failed)} check(s) failed: {', '.join(failed)}")
