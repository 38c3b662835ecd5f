"""Benchmark (by hand): what opening a journal study costs with the record-by-record check.

    python benchmarks/bench_study_store.py [--trials 2000]

Builds a journal of ``--trials`` finished trials (eight parameters and a user attribute each, as
an optimize study writes them), then times, best of 5, in the same process:

- baseline: Optuna's own ``load_study`` on a ``JournalStorage`` (it replays every record);
- ``study_store.open_store`` + ``load_study``: our check of every record (and the lock) first;
- an append of one finished trial through our flock lock against Optuna's default symlink lock.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import optuna  # noqa: E402
from optuna.storages.journal import JournalFileBackend, JournalStorage  # noqa: E402

from codegen.analysis import study_store  # noqa: E402


def best_of(fn, n: int = 5) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def build(path: Path, trials: int) -> None:
    study = optuna.create_study(storage=JournalStorage(JournalFileBackend(str(path))), study_name="s",
                                sampler=optuna.samplers.RandomSampler(seed=1))
    mem = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))

    def objective(t):
        t.set_user_attr("eval", {"feasible": True, "measures": {"slip": 1.0}})
        return sum(t.suggest_float(f"p{i}", 0, 1) for i in range(8))

    mem.optimize(objective, n_trials=trials)
    for t in mem.trials:
        study.add_trial(t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2000)
    n = ap.parse_args().trials
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.log"
        build(path, n)
        size = path.stat().st_size
        base = best_of(lambda: optuna.load_study(study_name="s",
                                                 storage=JournalStorage(JournalFileBackend(str(path)))))
        ours = best_of(lambda: optuna.load_study(study_name="s", storage=study_store.open_store(f"journal:{path}")
                                                 .storage))
        trial = optuna.load_study(study_name="s", storage=JournalStorage(JournalFileBackend(str(path)))).trials[0]
        other = Path(d) / "plain.log"  # each lock on its own journal (they are different lock files)
        other.write_bytes(path.read_bytes())
        plain = optuna.load_study(study_name="s", storage=JournalStorage(JournalFileBackend(str(other))))
        flocked = optuna.load_study(study_name="s", storage=study_store.open_store(f"journal:{path}").storage)
        t_plain, t_flock = float("inf"), float("inf")
        for _ in range(5):  # interleaved, so that both see the same disk (an append is one fsync)
            t_plain = min(t_plain, best_of(lambda: plain.add_trial(trial), 10))
            t_flock = min(t_flock, best_of(lambda: flocked.add_trial(trial), 10))
    print(f"journal of {n} trials, {size / 1e6:.1f} MB")
    print(f"{'what':<48}{'best, ms':>10}{'x baseline':>12}")
    for name, t, b in (("Optuna load_study (baseline)", base, base), ("open_store (check) + load_study", ours, base),
                       ("append one trial, Optuna's symlink lock (baseline)", t_plain, t_plain),
                       ("append one trial, our flock lock", t_flock, t_plain)):
        print(f"{name:<48}{t * 1e3:>10.2f}{t / b:>12.2f}")


if __name__ == "__main__":
    main()
