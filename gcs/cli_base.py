"""What every command of `link-gcs` (and `link-demo`) shares: the program name, the exit
statuses, `UserError` and `guarded`, which turns any error into one line on stderr and a
status (the traceback only with LINK_DEBUG=1), and the two printers `say` and `warn`."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

PROG = "link-gcs"
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UserError(Exception):
    """A problem the user can fix; printed as one line."""


def say(text: str) -> None:
    print(text, flush=True)


def warn(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def guarded(prog: str, action: Callable[[], int]) -> int:
    """Run a command: a user error is one line and status 2, Ctrl-C status 130, anything
    unexpected one line and status 1; the traceback only with LINK_DEBUG=1."""
    try:
        return action()
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get("LINK_DEBUG") == "1":
            raise
        print(f"{prog}: internal error: {type(exc).__name__}: {exc} "
              "(set LINK_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILED
