#!/usr/bin/env python
"""Transition-planning benchmark: random primitive pairs as in the paper (section V-B).

Prints a table per (radii, backend, assignment): success rate, median / 95th-percentile planning time,
the smallest separation reached, failures by reason; then the primitive-generation rejection figures and
the min-snap cost-matrix timing. See bench/README.md for the full runs.

    .venv/bin/python bench/transitions.py                       # quick: 50 pairs per radii set
    .venv/bin/python bench/transitions.py --pairs 1800 --workers 2 --radii sim --json bench/out/sim.json
    .venv/bin/python bench/transitions.py --pairs 20 --drones 100 --scheduler local:2   # on a Dask cluster
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from swarmchoreo.benchmarks.transitions import ASSIGNMENTS, BACKENDS, main_cli
from swarmchoreo.core.errors import ChoreoError


def _names(allowed: tuple[str, ...]) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        names = [part.strip() for part in text.split(",") if part.strip()]
        bad = [n for n in names if n not in (*allowed, "all")]
        if not names or bad:
            raise argparse.ArgumentTypeError(f"choose from {', '.join((*allowed, 'all'))} (comma-separated)")
        return names

    return parse


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=50, help="primitive pairs per radii set (default 50)")
    parser.add_argument("--drones", type=int, default=25, help="drones per primitive (default 25)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes, one core each (default 1)")
    parser.add_argument("--scheduler", default=None,
                        help="plan on a Dask cluster at ADDRESS, or local:K for a LocalCluster of K workers")
    parser.add_argument("--radii", choices=("sim", "exp", "both"), default="both",
                        help="collision radii: sim (0.14, 0.14, 0.35) m, exp (0.28, 0.28, 0.85) m, or both")
    parser.add_argument("--backend", type=_names(BACKENDS), default="auto",
                        help="scp, ipopt, auto or all (= scp and ipopt); a comma list such as scp,auto (default auto)")
    parser.add_argument("--assignment", type=_names(ASSIGNMENTS), default="min-snap",
                        help="min-snap, euclidean or all; a comma list (default min-snap)")
    parser.add_argument("--seed", type=int, default=0, help="base seed; case k uses SeedSequence(seed, spawn_key=(k,))")
    parser.add_argument("--json", metavar="PATH", default=None, help="also write every row and summary as JSON")
    parser.add_argument("--no-cost-matrix", action="store_true", help="skip the cost-matrix benchmark")
    parser.add_argument("--cost-matrix-sizes", type=int, nargs=2, metavar=("LARGE", "SMALL"), default=(1000, 100),
                        help="drone counts of the cost-matrix timing and of its per-pair comparison (1000 100)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from swarmchoreo.workflows.plan import planning_executor

    try:
        with planning_executor(scheduler=args.scheduler) as executor:
            main_cli(args.pairs, args.drones, args.workers, radii=args.radii, backend=args.backend,
                     assignment=args.assignment, seed=args.seed, json_path=args.json,
                     cost_matrix=not args.no_cost_matrix, cost_matrix_sizes=tuple(args.cost_matrix_sizes),
                     executor=executor)
    except ChoreoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # required: worker processes are spawned and re-import this file
    sys.exit(main())
