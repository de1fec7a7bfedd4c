"""How the agent's long actions end, written once: one goal at a time per slot (a second one
ends at once, aborted, "busy: ..."), every failure answered with its message (a bug too, as
"internal error: ..." with the traceback logged), and the goal ended succeeded, canceled or
aborted by what the work reports."""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from typing import Any


def serve_goal(goal_handle: Any, res: Any, slot: threading.Lock, busy: str,
               work: Callable[[], str], errors: tuple[type[BaseException], ...], logger: Any,
               what: str) -> Any:
    """Run `work()` in `slot`. It fills `res` and returns "succeeded", "canceled" or
    "aborted"; an `errors` exception (or any other) aborts with its message in
    `res.message`. Logs the outcome under `what`."""
    if not slot.acquire(blocking=False):
        res.message = busy
        goal_handle.abort()
        return res
    end = "aborted"
    try:
        end = work()
    except errors as exc:
        res.message = str(exc)
        logger.error(f"{what}: {res.message}")
    except Exception as exc:  # a bug must still answer the goal with what went wrong
        res.message = f"internal error: {type(exc).__name__}: {exc}"
        logger.error(f"{what}: {res.message}\n{traceback.format_exc()}")
    finally:
        slot.release()
    if end == "canceled":
        goal_handle.canceled()
    elif end == "succeeded":
        logger.info(f"{what}: {res.message}")
        goal_handle.succeed()
    else:
        goal_handle.abort()
    return res
