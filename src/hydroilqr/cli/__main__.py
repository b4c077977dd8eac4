"""``python -m hydroilqr.cli``: the ``hydroilqr`` command."""

import sys

from hydroilqr.cli.app import main

if __name__ == "__main__":
    sys.exit(main())
