"""The verbose iteration table."""

from __future__ import annotations

import io

from rich.console import Console

from hydroilqr.core.result import IterationRecord
from hydroilqr.ilqr.portfolio import DEFAULT_MEMBERS
from hydroilqr.viz.progress import IterationTable


def test_the_table_names_every_default_member_whole():
    out = io.StringIO()
    table = IterationTable(Console(file=out, width=200, color_system=None))
    for member in DEFAULT_MEMBERS:
        table.member = member.name
        table(IterationRecord(1, 4.79, 0.1, 0.05, 0.5, 20.0, True, 2, 0.01, 0.002, 0.003))
    rows = out.getvalue().splitlines()[1:]
    assert [row.split()[0] for row in rows] == [m.name for m in DEFAULT_MEMBERS]
