"""Worker processes that die with their owner, however it ends (SIGKILL included).

On Linux through ``PR_SET_PDEATHSIG``, elsewhere (and as a backstop) through a thread that
notices the worker has been re-parented.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path

_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
_WATCH_PERIOD = 0.25  # seconds between the fallback watcher's checks of the parent


def _set_parent_death_signal() -> bool:
    """Asks Linux to SIGKILL this process when its parent exits; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _owner_gone(owner: int) -> bool:
    try:
        os.kill(owner, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    try:  # a killed owner nobody has reaped yet is a zombie: dead, though its pid exists
        return Path(f"/proc/{owner}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return False


def _watch_parent(parent: int, owner: int) -> None:
    # Re-parenting (to init or a subreaper) is how a process sees its parent die; the owner is
    # checked as well because under forkserver the direct parent is the fork server.
    while True:
        time.sleep(_WATCH_PERIOD)
        if os.getppid() != parent or _owner_gone(owner):
            os._exit(1)


def _release_fork_server() -> None:
    # The fork server exits when the last holder of its "alive" pipe closes it, but it hands
    # that pipe to every worker it forks; let go of it so that the server, and with it (by
    # the death signal) this worker, end when the owner ends.
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)
        server._forkserver_alive_fd = None


def _init_worker(owner: int, start_method: str) -> None:
    """Worker initializer: die with the parent; leave Ctrl-C to the parent, which shuts down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A worker rebuilds the owner's system from its recipe: Drake's warnings about the model
    # (a vendor URDF's inertia, say) were the owner's to report, once, not once per worker.
    logging.getLogger("drake").setLevel(logging.ERROR)
    parent = os.getppid()
    # The death signal follows the *thread* that forked this worker; only the fork server's
    # (single, permanent) thread is safe to bind to. spawn and fork workers may have been
    # started from any thread of the owner, so they rely on the watcher alone.
    if start_method == "forkserver":
        _release_fork_server()
        _set_parent_death_signal()
    if parent == 1 or (start_method != "forkserver" and parent != owner):
        os._exit(1)  # the parent died before the death signal was armed
    threading.Thread(target=_watch_parent, args=(parent, owner), daemon=True,
                     name="hydroilqr-parent-watch").start()
