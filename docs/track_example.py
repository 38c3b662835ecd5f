"""Make docs/track-example.csv: a synthetic laser-tracker recording of the left-hind foot (run by hand).

There is no tracker here, so the "measurement" is the MuJoCo walk of the trot
program's own pulse table (codegen.analysis.tracksynth.foot_trace: the foot relative to
its hip, as a tracker sees it with the body on a stand), put into a tracker
frame and clock with the known values below.  The program is what

    zmc-gait generate --trajectory quintic -o out/trot.bas

writes (10 cycles, the paper's parameters); check the recording against it with

    zmc-gait track out/trot.bas docs/track-example.csv --plot docs/img/track.png

Run from the repository root:

    python docs/track_example.py            # writes docs/track-example.csv and docs/track-example.truth.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from codegen.analysis import tracksynth as ts
from codegen.fileio import atomic_write_many
from codegen.motion.gait import default_duty, get_gait
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams

CYCLES = 10  #: zmc-gait generate's default
SETTLE_S = 0.5  #: the physics check's default settle time before the walk
#: The tracker's placement: a left-handed frame (mirrored), turned and standing 2 m away.
ROTATION = Rotation.from_euler("zyx", [35.0, -12.0, 80.0], degrees=True).as_matrix() @ np.diag([1.0, 1.0, -1.0])
TRANSLATION_MM = np.array([1834.2, -652.7, 412.9])
TIME_OFFSET_S = 3.2  #: tracker time of the gait's start (the operator pressed record earlier)
CLOCK_PPM = 50.0  #: the tracker's clock runs fast by this much
RATE_HZ = 200.0
NOISE_MM = 0.05  #: per axis, Gaussian
DROPOUT = 0.02  #: fraction of samples lost (bursts of 1-5)
SEED = 13


def main(out: Path = Path("docs")) -> None:
    robot, gait = default_robot(), get_gait("trot")
    params = TrajectoryParams(h1=robot.leg.h1, duty=default_duty(robot, gait))  # as `zmc-gait generate`
    trace = ts.foot_trace(robot, "quintic", params, gait, float(CYCLES), "LH", settle_s=SETTLE_S)
    X = ts.TrackerTransform(ROTATION, TRANSLATION_MM, TIME_OFFSET_S, 1.0 / (1.0 + CLOCK_PPM * 1e-6))
    t, p, missing = ts.to_tracker(trace, X, rate_hz=RATE_HZ, noise_mm=NOISE_MM, dropout=DROPOUT, seed=SEED)
    truth = {
        "rotation_leg_to_tracker": ROTATION.tolist(), "translation_mm": TRANSLATION_MM.tolist(),
        "mirrored": True, "time_offset_s": TIME_OFFSET_S, "clock_ratio": X.clock_ratio, "rate_hz": RATE_HZ,
        "noise_mm": NOISE_MM, "dropout": DROPOUT, "seed": SEED, "leg": "LH", "cycles": CYCLES,
        "table_sha256": trace.table_sha256, "rows": int(t.size), "rows_missing": int(missing.sum()),
    }
    atomic_write_many({
        out / "track-example.csv": ts.tracker_csv(t, p, missing),
        out / "track-example.truth.json": json.dumps(truth, indent=2, sort_keys=True) + "\n",
    })
    print(f"wrote {out / 'track-example.csv'} ({t.size} rows, {int(missing.sum())} lost) and the truth beside it")


if __name__ == "__main__":
    main()
