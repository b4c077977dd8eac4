"""Every example: the default solver against the paper's algorithm in the same run.

Same as ``hydroilqr benchmark``; prints one JSON line per run, comparison and scaling point.

Usage: python benchmarks/bench_all.py [--workers 2] [--cases cart-pole-wall,kinova-forward]
"""

from __future__ import annotations

import sys

from hydroilqr.cli.app import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", *sys.argv[1:]]))
