"""Work on a daemon thread whose outcome is a `Future` (a model loading beside other work):
unlike a pool's worker, it holds up neither a caller that gives up waiting (a cancelled ingest
stops at its next progress report) nor the process's exit."""
from __future__ import annotations

import threading
from concurrent.futures import Future
from typing import Any, Callable


def in_background(fn: Callable[[], Any], name: str) -> Future:
    """Start `fn()` on a daemon thread named `name`; its result or error lands in the future."""
    future: Future = Future()

    def run() -> None:
        try:
            future.set_result(fn())
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for the result
            future.set_exception(exc)

    threading.Thread(target=run, name=name, daemon=True).start()
    return future
