"""Benchmark (by hand): ``upload --via zmotion`` upload + verify time of the trot program against
the fake libzmotion.so (a test double built here with the system C compiler) and the simulator.

    python benchmarks/bench_zmotion.py [--dt 0.01 0.001] [--repeat 5]

For each program (the generated trot, 10 cycles, at each --dt) it times, in the same process:

  pipeline   steps 1-6 of hil.zmotion.upload.upload_zmotion (parse, ?*max, download as ZAux_BasDown,
             state, banner, TABLE read back 15 values a command), without the release;
  baseline   the bare library calls the pipeline cannot avoid on the same connection: one download
             (ZMC_MakeOneFileZpj + ZMC_MakeZarAndRamRun2 + ZMC_Resume) and as many ZMC_Execute calls
             of a trivial command (``?0``) as the pipeline makes;

and prints both (median and best of --repeat), the calls made, and their ratio (the pipeline's
own cost: local parse, comparisons, the banner wait). Against a real controller each call costs
a round trip (0.15-0.35 ms over Ethernet, third-party figure; more over 38400-baud serial), so
the number of calls is the figure that carries over.

It also measures what containing the library costs (the library runs in a supervised child
process, hil.zmotion.session): the time to start that process and load the library, and one
``ZMC_Execute("?0")`` through the child against the same call made in this process with the
plain binding (hil.zmotion.binding), on the same fake and simulator, as microseconds per call
and their ratio. With ``--real PATH`` (default: the 192k build in ../shared/vendor/zmotion/lib
when it is there) it times the same for the real library: loading it, and packing the
generated trot offline (``ZMC_MakeOneFileZpj``) through the child and in-process.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fake_zmotion import support  # noqa: E402
from fake_zmotion_alt import build as alt_build  # noqa: E402

from hil.zmotion.binding import LibraryLocation, ZmotionLibrary  # noqa: E402
from hil.zmotion.session import load  # noqa: E402
from hil.zmotion.upload import Target, upload_zmotion  # noqa: E402


def make_program(d: Path, dt: float) -> Path:
    """The trot bundle (10 cycles) at table step ``dt``, following contract C1."""
    return support.c1_program(d, f"trot_{int(round(dt * 1000))}ms", cycles=10, dt=dt)


def run_pipeline(so: Path, bas: Path) -> tuple[float, int, int, dict[int, float]]:
    with support.serve() as door:
        os.environ["ZMOTION_FAKE_ADDR"] = door.address  # read by the fake in the library's process
        with load(so) as lib:
            t0 = time.perf_counter()
            r, _ = upload_zmotion(bas, Target(port=10), lib=lib, poll_interval=0.0)
            dt = time.perf_counter() - t0
        return dt, len(door.calls), door.calls.count("EXEC"), r.step_seconds


def run_baseline(so: Path, bas: Path, n_exec: int) -> float:
    with support.serve() as door:
        os.environ["ZMOTION_FAKE_ADDR"] = door.address
        with load(so) as lib:
            t0 = time.perf_counter()
            with lib.open_com(10) as conn:
                conn.bas_down(bas)
                for _ in range(n_exec):
                    conn.execute("?0")
            return time.perf_counter() - t0


def time_load(so: Path, repeat: int) -> list[float]:
    """Wall seconds to start the library's process, load the library and check that it packs."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        with load(so):
            out.append(time.perf_counter() - t0)
    return out


def per_call(so: Path, n: int) -> tuple[float, float]:
    """Microseconds per ZMC_Execute("?0"): through the supervised child, and in this process."""
    with support.serve() as door:
        os.environ["ZMOTION_FAKE_ADDR"] = door.address
        with load(so) as lib, lib.open_com(10) as conn:
            t0 = time.perf_counter()
            for _ in range(n):
                conn.execute("?0")
            remote = (time.perf_counter() - t0) / n * 1e6
        local_lib = ZmotionLibrary(LibraryLocation(so))  # the bare binding, in this process
        with local_lib.open_com(10) as conn:
            t0 = time.perf_counter()
            for _ in range(n):
                conn.execute("?0")
            local = (time.perf_counter() - t0) / n * 1e6
    return remote, local


def per_state_call(alt_so: Path, n: int) -> tuple[float, float]:
    """Microseconds per ZMC_GetState on the plain-C fake (it answers in the library, no
    simulator behind it: the figure is the cost of the supervision itself), through the
    child and in this process."""
    with load(alt_so) as lib, lib.open_eth("127.0.0.1") as conn:
        t0 = time.perf_counter()
        for _ in range(n):
            conn.state()
        remote = (time.perf_counter() - t0) / n * 1e6
    with ZmotionLibrary(LibraryLocation(alt_so)).open_eth("127.0.0.1") as conn:
        t0 = time.perf_counter()
        for _ in range(n):
            conn.state()
        local = (time.perf_counter() - t0) / n * 1e6
    return remote, local


def real_pack(real: Path, bas: Path, n: int) -> tuple[float, float]:
    """Milliseconds per ZMC_MakeOneFileZpj of ``bas`` (staged as an upload stages it) with the
    real library: through the child, and in this process."""
    from hil.zmotion.packing import controller_name, staged

    with staged(bas.read_bytes(), controller_name(bas)) as f:
        with load(real) as lib:
            t0 = time.perf_counter()
            for _ in range(n):
                lib.make_zpj(f)
            remote = (time.perf_counter() - t0) / n * 1e3
        local_lib = ZmotionLibrary(LibraryLocation(real))
        t0 = time.perf_counter()
        for _ in range(n):
            local_lib.make_zpj(str(f))
        local = (time.perf_counter() - t0) / n * 1e3
    return remote, local


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, nargs="+", default=[0.01, 0.001])
    ap.add_argument("--repeat", type=int, default=5)
    default_real = ROOT.parent / "shared" / "vendor" / "zmotion" / "lib" / "libzmotion-192k.so"
    ap.add_argument("--real", type=Path, default=default_real if default_real.is_file() else None,
                    help="a real libzmotion.so to time too (default: the 192k build beside the repository)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        so = support.build_fake(d)
        if so is None:
            sys.exit("no C compiler: cannot build the fake libzmotion.so")
        loads = time_load(so, args.repeat)
        print(f"load (start the library's process, dlopen, pack a test file): median {statistics.median(loads):.3f} s, "
              f"best {min(loads):.3f} s")
        remote, local = per_call(so, 2000)
        print(f"ZMC_Execute('?0') via the simulator, 2000 calls: {remote:.0f} us through the child, {local:.0f} us "
              f"in-process (ratio {remote / local:.2f})")
        remote, local = per_state_call(alt_build.build(d, "libalt.so"), 20000)
        print(f"ZMC_GetState on the plain-C fake, 20000 calls: {remote:.1f} us through the child, {local:.1f} us "
              f"in-process (supervision costs {remote - local:.1f} us a call)")
        if args.real is not None:
            real_loads = time_load(args.real, args.repeat)
            remote, local = real_pack(args.real, make_program(d, 0.01), 50)
            print(f"real {args.real.name}: load median {statistics.median(real_loads):.3f} s; ZMC_MakeOneFileZpj of "
                  f"the trot {remote:.2f} ms through the child, {local:.2f} ms in-process")
        print(f"{'program':<22} {'pipeline s (median/best)':>26} {'baseline s':>12} {'ratio':>6} {'calls':>6} "
              f"{'TABLE values':>13}")
        for dt in args.dt:
            bas = make_program(d, dt)
            runs = [run_pipeline(so, bas) for _ in range(args.repeat)]
            times = [r[0] for r in runs]
            calls, n_exec = runs[0][1], runs[0][2]
            base = [run_baseline(so, bas, n_exec) for _ in range(args.repeat)]
            from codegen.program.bundle import load_bundle

            values = load_bundle(bas, require_table=True).table.positions.size
            med, bmed = statistics.median(times), statistics.median(base)
            print(f"trot dt={dt * 1000:g} ms ({bas.stat().st_size} B) {med:>10.3f} / {min(times):<10.3f} "
                  f"{bmed:>12.3f} {med / bmed:>6.2f} {calls:>6} {values:>13}")
            steps = {k: statistics.median(r[3][k] for r in runs) for k in runs[0][3]}
            print("    median s per step: " + ", ".join(f"{k}: {v:.3f}" for k, v in sorted(steps.items())))


if __name__ == "__main__":
    main()
