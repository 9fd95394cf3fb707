"""Turn errors into one line on stderr and a documented exit code.

User errors (:class:`monocap.errors.MonocapError`, and OS errors a user causes) print
``monocap: error: ...``; any other exception is a bug in monocap and prints
``monocap: internal error: ...`` with exit code 70, or its traceback under ``--debug``.
"""

from __future__ import annotations

import errno
import functools
import logging
from collections.abc import Callable
from typing import TypeVar

import typer

from monocap.errors import DiskFull, MonocapError, PermissionDenied

log = logging.getLogger(__name__)
Fn = TypeVar("Fn", bound=Callable)

# click's base of usage errors (typer.BadParameter, ...): vendored or not, depending on typer.
ClickException = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")
INTERNAL_ERROR = 70  # sysexits' EX_SOFTWARE (docs/cli.md)
_debug = False


def set_debug(on: bool) -> None:
    """``monocap --debug``: let a bug's exception through with its traceback."""
    global _debug
    _debug = on


def as_user_error(err: OSError) -> MonocapError | None:
    """Map an OS error a user can cause (full disk, no permission) to a MonocapError."""
    if err.errno == errno.ENOSPC:
        return DiskFull(f"no space left on device while writing {err.filename or 'results'}")
    if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return PermissionDenied(f"permission denied: {err.filename or err}")
    return None


def handle_errors(fn: Fn) -> Fn:
    """Decorate a command so MonocapError (and OS errors a user causes) exit cleanly."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except MonocapError as err:
            typer.echo(f"monocap: error: {err}", err=True)
            raise typer.Exit(code=err.exit_code) from err
        except OSError as err:
            mapped = as_user_error(err)
            if mapped is None:
                raise
            typer.echo(f"monocap: error: {mapped}", err=True)
            raise typer.Exit(code=mapped.exit_code) from err
        except KeyboardInterrupt as err:
            typer.echo("monocap: interrupted; rerun the same command to resume", err=True)
            raise typer.Exit(code=130) from err
        except (typer.Exit, typer.Abort, ClickException):
            raise
        except Exception as err:  # a bug: one clear line, the traceback on demand
            if _debug:
                raise
            log.debug("internal error", exc_info=True)
            typer.echo(
                f"monocap: internal error: {type(err).__name__}: {err} (a bug in monocap; "
                "rerun with `monocap --debug ...` for the traceback)",
                err=True,
            )
            raise typer.Exit(code=INTERNAL_ERROR) from err

    return wrapper  # type: ignore[return-value]
