"""Differential test of the periodic skip (issue 18 item 1): generated programs run with the skip and
every tick simulated give the same verdict, final state, console and expanded trace.

The programs (``tests/skip_programs.py``) mix counters, TICKS, scripted inputs, side tasks writing
TABLE / VR / MODBUS_REG, and nested conditions, including the two shapes that fooled the old skip;
a third of the skipped runs are driven in steps, as a stepwise host does (``run_in_steps``).
A bounded, derandomized sample runs here; ``benchmarks/bench_skip.py`` runs 10,000 and more.  The
last two tests show the sample is sharp: a skip that ignores TICKS, or the counters' guards, fails it.
"""

from __future__ import annotations

from hypothesis import HealthCheck, Phase, find, given, settings

import skip_programs as sp

SAMPLE = settings(max_examples=200, derandomize=True, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))


def test_generated_programs_give_the_same_result_with_the_skip_as_without_it():
    seen = {"runs": 0, "skipped": 0, "failed": 0}

    @SAMPLE
    @given(sp.cases())
    def same(case):
        full, fast = sp.run_both(case)
        assert sp.mismatch(full, fast) is None, case.source
        seen["runs"] += 1
        seen["skipped"] += fast.skipped
        seen["failed"] += bool(full.verdict) and not full.verdict[0]

    same()
    # the sample is worth something only if it skips often and has verdicts of both kinds
    assert seen["skipped"] >= seen["runs"] // 20
    assert 0 < seen["failed"] < seen["runs"]


#: the first mismatch found is enough (no shrinking: that would cost many more runs); the mutants below
#: are found after 65 and 161 examples
FIRST = settings(SAMPLE, max_examples=600, phases=(Phase.generate,))


def _a_mismatch(case) -> bool:
    return sp.mismatch(*sp.run_both(case)) is not None


def test_the_sample_catches_a_skip_that_takes_ticks_for_stored_state(monkeypatch):
    from hil.controller import skip_proof
    from hil.zbasic import names as N

    monkeypatch.setattr(skip_proof, "COVERED_SYSTEM", skip_proof.COVERED_SYSTEM | {N.SID["TICKS"]})
    case = find(sp.cases(), _a_mismatch, settings=FIRST)
    assert "TICKS" in case.source


def test_the_sample_catches_a_skip_that_ignores_the_counters_guards(monkeypatch):
    from hil.controller import periodic

    monkeypatch.setattr(periodic, "_periods_within_guards", lambda v0, v, d, guards, m: m)
    find(sp.cases(), _a_mismatch, settings=FIRST)
