"""The robustness suite: default solver vs the paper's algorithm on 33 untuned problems.

Same as ``hydroilqr benchmark --suite robustness``: one JSON line per solve and per case
(cost and time ratios, default / vanilla), a summary line, a table on stderr, and
robustness.jsonl + ratios.png in the output directory. The grid is fixed in
``hydroilqr.tasks.robustness``.

Usage: python benchmarks/bench_robustness.py [--workers 2] [--cases 'cart-pole-*'] [--quick]
       [--option mu_init=1] [--solver-options opts.json] [-o results/robustness]
"""

from __future__ import annotations

import sys

from hydroilqr.cli.app import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "--suite", "robustness", *sys.argv[1:]]))
