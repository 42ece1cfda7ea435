"""Reproducible benchmarks of the planning stack (random primitive pairs as in the paper, section V-B).

:mod:`swarmchoreo.benchmarks.transitions` holds the seeded generator of random motion-primitive pairs,
the process-pool runner that plans every pair with :func:`swarmchoreo.plan_transition`, and the
cost-matrix benchmark. Nothing here is imported by the rest of the library.
"""

from swarmchoreo.benchmarks.transitions import (
    KINDS,
    RADII,
    BenchCase,
    BenchResult,
    BenchRow,
    CostMatrixBenchmark,
    GeneratorStats,
    GroupSummary,
    case,
    case_rng,
    cases,
    cost_matrix_benchmark,
    default_space,
    generation_limits,
    main_cli,
    pairwise_min_snap_costs,
    random_pair,
    random_primitive,
    reason_category,
    run_benchmark,
)

__all__ = [
    "KINDS",
    "RADII",
    "BenchCase",
    "BenchResult",
    "BenchRow",
    "CostMatrixBenchmark",
    "GeneratorStats",
    "GroupSummary",
    "case",
    "case_rng",
    "cases",
    "cost_matrix_benchmark",
    "default_space",
    "generation_limits",
    "main_cli",
    "pairwise_min_snap_costs",
    "random_pair",
    "random_primitive",
    "reason_category",
    "run_benchmark",
]
