"""The main-script guard: non-fork workers re-run the main script before their first task."""

from __future__ import annotations

import ast
import multiprocessing
import sys
from multiprocessing import spawn
from pathlib import Path

from hydroilqr.core.errors import InputError

_GUARD_FIX = "put the script's code under `if __name__ == '__main__':` (or use workers=1)"


def _is_main_guard(test: ast.expr) -> bool:
    """Whether ``test`` is ``__name__ == "__main__"`` (either way round)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)):
        return False

    def is_name(node):
        return isinstance(node, ast.Name) and node.id == "__name__"

    def is_main(node):
        return isinstance(node, ast.Constant) and node.value == "__main__"

    left, right = test.left, test.comparators[0]
    return (is_name(left) and is_main(right)) or (is_main(left) and is_name(right))


def _guarded_lines(source: str) -> list[tuple[int, int]]:
    """Line ranges of the ``if __name__ == "__main__":`` blocks of a module's source."""
    return [(node.lineno, node.end_lineno or node.lineno) for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.If) and _is_main_guard(node.test)]


def check_main_guard(start_method: str) -> None:
    """Refuses to start non-fork workers from a main script's unguarded top-level code.

    ``forkserver`` and ``spawn`` workers run the main script again (as ``__mp_main__``) before
    their first task. Started from code that is not under ``if __name__ == "__main__":``, each
    worker would try to start a pool of its own while bootstrapping; multiprocessing kills it
    for that and the pool breaks with an error that does not say why. Detected here from the
    call stack and the script's source, before any process starts; where either is not
    available (an interactive session, a compiled script) nothing is checked.

    Raises:
        InputError: The pool is being started by the main script's unguarded code, or by a
            worker re-running it.
    """
    if start_method == "fork":
        return
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise InputError(f"a worker process re-ran the main script and reached code that starts "
                         f"workers: {_GUARD_FIX}")
    main = sys.modules.get("__main__")
    try:
        prep = spawn.get_preparation_data("hydroilqr-check")
    except Exception:  # a best-effort diagnosis must never stop a pool
        return
    # What the workers will re-run (multiprocessing skips a package's __main__ module).
    name = prep.get("init_main_from_name")
    if name is None and "init_main_from_path" not in prep:
        return
    if name is not None and (name == "__main__" or name.endswith(".__main__")):
        return
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is getattr(main, "__dict__", None)):
        frame = frame.f_back
    if frame is None:
        return  # started later, from a thread or callback: the script's top level is past
    try:
        source = Path(frame.f_code.co_filename).read_text(encoding="utf-8")
        guards = _guarded_lines(source)
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return
    line = frame.f_lineno
    if not any(start <= line <= stop for start, stop in guards):
        script = Path(frame.f_code.co_filename).name
        raise InputError(f"{script} line {line} starts worker processes from top-level code "
                         f"that every worker would re-run: {_GUARD_FIX}")
