"""What the server's event loop does with a next-tick callback, for the tests' stand-in
documents: call it, and run the coroutine a coroutine function returns
(:func:`app.server.scheduler.on_loop` hands over coroutine functions)."""

from __future__ import annotations

import asyncio
import inspect

__all__ = ["run_callback"]


def run_callback(callback) -> None:
    """Call ``callback()``; if it returns a coroutine, run it to its end."""
    result = callback()
    if inspect.iscoroutine(result):
        asyncio.run(result)
