"""Judging a plan or a walk: trajectory metrics and figures, sample reports, the MuJoCo physics check, terrain, the optimiser and its study storage, measured foot paths."""
