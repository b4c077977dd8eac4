"""Writes committed URDF models from the parameter files in ``params/``.

Run ``python -m hydroilqr.models.generate`` after changing a parameter file or a modelling choice;
``--check`` only verifies that the committed URDFs are up to date. The library loads the
URDFs directly and never imports this module, so PyYAML is needed here only.

The robots' modelling choices are in :mod:`hydroilqr.models.generate_kinova` and
:mod:`hydroilqr.models.generate_mini_cheetah`, the URDF writer they share in
:mod:`hydroilqr.models.urdf`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hydroilqr.models import generate_kinova, generate_mini_cheetah


def outputs() -> dict[Path, str]:
    """Every generated model file (Kinova and Mini Cheetah) and its text."""
    return {generate_kinova.KINOVA_OUTPUT: generate_kinova.text(),
            generate_mini_cheetah.OUTPUT: generate_mini_cheetah.text()}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: writes (or with ``--check`` verifies) the generated URDFs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="only check that the committed files are up to date"
    )
    args = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(path)
            continue
        path.write_text(text)
        print(f"wrote {path}")
    for path in stale:
        print(f"{path} is out of date; rerun without --check", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
