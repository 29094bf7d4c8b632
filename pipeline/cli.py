"""Command-line plumbing shared by every entry point: logging set-up and one-line user errors."""
from __future__ import annotations

import functools
import logging
import sys
from typing import Callable, TypeVar

from pipeline.errors import UserError
from pipeline.io import write_error

F = TypeVar("F", bound=Callable[..., object])


def setup_logging(level: int = logging.INFO) -> None:
    """Log to stderr with a compact format (stages log, they do not print)."""
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s", datefmt="%H:%M:%S")


def entry_point(func: F) -> F:
    """Wrap a `main()`: a UserError becomes one line on stderr and exit status 2, without a traceback."""

    @functools.wraps(func)
    def wrapper(*args: object, **kwargs: object) -> object:
        setup_logging()
        try:
            return func(*args, **kwargs)
        except UserError as err:
            print(f"error: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        except (OSError, RuntimeError) as err:
            # a full disk or an unwritable folder met outside pipeline.io's atomic helpers: still one line
            user = write_error(err, getattr(err, "filename", None))
            if user is None:
                raise
            print(f"error: {user}", file=sys.stderr)
            raise SystemExit(2) from None
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            raise SystemExit(130) from None

    return wrapper  # type: ignore[return-value]
