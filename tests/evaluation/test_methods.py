"""The comparison table: the faithful baselines keep Algorithm 1's settings, bayeskino's options are its own."""

from __future__ import annotations

import dataclasses

from bayeskino.containers import PlannerConfig
from bayeskino.evaluation.run import default_methods


def test_faithful_baselines_keep_algorithm1_and_bayeskino_spends_the_same_budget():
    base = PlannerConfig()
    methods = {m.name: m for m in default_methods(base)}
    faithful = dataclasses.replace(base, time_limit_s=None)
    for name in ("algorithm1", "algorithm1_published"):
        m = methods[name]
        assert m.planner == faithful and m.attempts == 1 and m.alternate is None
        assert not m.planner.repair and m.planner.perturbations == 0 and not m.planner.goal_completion
    assert methods["algorithm1_published"].endpoint_only and not methods["algorithm1"].endpoint_only
    b = methods["bayeskino"]
    # every restart repairs: first the bump, then the null-space fallback that keeps the tool position
    assert b.planner.repair and b.planner.repair_nullspace == "position" and b.alternate is None
    # restarts: the same iteration budget per slice as Algorithm 1's N_max
    assert b.attempts * b.planner.max_iterations == base.max_iterations
    assert b.planner.time_limit_s is None
