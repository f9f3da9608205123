"""The worker of :mod:`skyquery.routing.watchdog` (``python -m skyquery.routing.search_worker``).

It reads the caller's ``sys.path`` (one frame), imports OR-Tools' back end once, answers
``"ready"``, then runs one pickled callable per frame and answers ``("ok", result)`` or
``("error", "Type: message")``, until its input closes. Its own prints and OR-Tools' logs
go to stderr, so that stdout carries frames only. On Linux it dies with its parent (a
hung search must not outlive the caller).
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
from typing import BinaryIO

from skyquery.routing.watchdog import HEADER, send_frame


def _read_exact(stream: BinaryIO, n: int) -> bytes | None:
    data = b""
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def _read_frame(stream: BinaryIO) -> bytes | None:
    """The next frame's pickle, or None when the input closed."""
    head = _read_exact(stream, HEADER.size)
    if head is None:
        return None
    (n,) = HEADER.unpack(head)
    return _read_exact(stream, n)


def _run(body: bytes) -> bytes:
    """One job: unpickle, call, pickle the answer; any failure becomes an error answer."""
    try:
        fn = pickle.loads(body)
        return pickle.dumps(("ok", fn()), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as e:  # reported to the caller, which logs it and goes on
        return pickle.dumps(("error", f"{type(e).__name__}: {e}"))


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))


def main() -> None:
    _die_with_parent()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the frames
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    head = _read_frame(inp)
    if head is None:
        return
    path = pickle.loads(head)
    sys.path[:] = [p for p in path if isinstance(p, str)]
    import skyquery.routing.solve_ortools  # noqa: F401  (the searches' module, imported once)

    send_frame(out, pickle.dumps("ready"))
    while (body := _read_frame(inp)) is not None:
        send_frame(out, _run(body))


if __name__ == "__main__":
    main()
