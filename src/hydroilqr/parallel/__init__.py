"""The worker pool alone: local processes started by forkserver that die with their owner, the
main-script guard, and contiguous chunks of knots; any ``concurrent.futures.Executor`` works."""

from hydroilqr.parallel.chunks import balanced_chunks, contiguous_chunks, guided_chunks
from hydroilqr.parallel.guard import check_main_guard
from hydroilqr.parallel.pool import (
    SAFE_START_METHODS,
    WorkerPool,
    default_start_method,
    process_executor,
)

__all__ = [
    "SAFE_START_METHODS",
    "WorkerPool",
    "balanced_chunks",
    "check_main_guard",
    "contiguous_chunks",
    "default_start_method",
    "guided_chunks",
    "process_executor",
]
