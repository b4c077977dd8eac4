"""Opt-in console output: a per-iteration table and progress bars, drawn with ``rich``.

Library calls print nothing; pass an :class:`IterationTable` as the solver callback to see one
row per iteration (the CLI does so with ``--verbose``).
"""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from hydroilqr.core.result import IterationRecord

_COLUMNS = (
    ("iter", 5),
    ("cost", 12),
    ("expected", 10),
    ("actual", 10),
    ("step", 8),
    ("mu", 8),
    ("ls", 3),
    ("deriv s", 8),
    ("bwd s", 7),
    ("fwd s", 7),
)
_MEMBER_WIDTH = 11  # the default members ("damped-kp", "paper-kp") whole


class IterationTable:
    """Solver callback printing one aligned row per iteration to a rich console (stderr).

    A portfolio sets :attr:`member` to the name of the member whose record comes next; rows
    then start with it.
    """

    def __init__(self, console: Console | None = None, title: str = "") -> None:
        self.console = console or Console(stderr=True)
        self.title = title
        self.member: str | None = None
        self._header_done = False

    def _header(self) -> None:
        if self.title:
            self.console.print(f"[bold]{self.title}[/bold]")
        member = [("member", _MEMBER_WIDTH)] if self.member is not None else []
        self.console.print(
            " ".join(f"{name:>{width}}" for name, width in (*member, *_COLUMNS)),
            style="bold",
            highlight=False,
            soft_wrap=True,
        )
        self._header_done = True

    def __call__(self, record: IterationRecord) -> None:
        if not self._header_done:
            self._header()
        style = None if record.accepted else "dim"
        member = () if self.member is None else (f"{self.member[:_MEMBER_WIDTH]:>{_MEMBER_WIDTH}}",)
        cells = (
            *member,
            f"{record.iteration:>5d}",
            f"{record.cost:>12.6g}",
            f"{record.expected_reduction:>10.3g}",
            f"{record.actual_reduction:>10.3g}",
            f"{record.step_size:>8.3g}",
            f"{record.regularization:>8.2g}",
            f"{record.line_search_trials:>3d}",
            f"{record.time_derivatives:>8.3f}",
            f"{record.time_backward:>7.3f}",
            f"{record.time_forward:>7.3f}",
        )
        self.console.print(" ".join(cells), style=style, highlight=False, soft_wrap=True)


def progress_bar(console: Console | None = None, disable: bool = False) -> Progress:
    """A progress bar with count, elapsed time and ETA (used by sweeps and receding horizon)."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=console or Console(stderr=True),
        disable=disable,
    )


def comparison_table(records: list[dict], console: Console | None = None) -> None:
    """Prints the benchmark's ``comparison`` records as a table (stderr by default)."""
    from rich.table import Table

    def fmt(value, spec: str) -> str:
        return "-" if value is None else format(value, spec)

    table = Table(title="default solver vs the paper's algorithm (same run; costs, time ratios)")
    table.add_column("case", no_wrap=True)
    for name in ("vanilla", "default", "not worse", "speedup", "to cost"):
        table.add_column(name, justify="right", no_wrap=True)
    for r in records:
        if r.get("kind") != "comparison":
            continue
        table.add_row(r["case"], fmt(r["cost_vanilla"], ".4g"), fmt(r["cost_default"], ".4g"),
                      "yes" if r["cost_not_worse"] else "no", fmt(r["speedup"], ".2f") + "x",
                      fmt(r.get("speedup_to_baseline_cost"), ".2f") + (
                          "x" if r.get("speedup_to_baseline_cost") else ""))
    (console or Console(stderr=True)).print(table)
