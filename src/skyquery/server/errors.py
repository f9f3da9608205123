"""The server's errors and the one JSON error shape every error response has.

Every error answer, on every route, is ``{"ok": false, "error": "<one sentence>",
"status": <code>}`` (``../shared/STYLE.md``), never a stack trace. :func:`install_handlers`
registers the four handlers that make it so: Starlette's ``HTTPException`` (404s of unknown
routes, 405s), FastAPI's ``RequestValidationError`` (422 with the field's location),
:class:`~skyquery.errors.SkyQueryError` (its status from :data:`STATUS_OF`), and a catch-all
500 whose message says it is a bug and names no internals.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from skyquery.errors import (
    FlightConflictError,
    NotFoundError,
    ParamError,
    ProgramError,
    SkyQueryError,
    StoreError,
)

log = logging.getLogger("skyquery.server")


class AuthError(SkyQueryError, PermissionError):
    """A mutating request came without the server's token, or with another one."""


class PayloadTooLargeError(SkyQueryError, ValueError):
    """An upload is larger than the server's limit."""


class ConflictError(SkyQueryError, ValueError):
    """The request conflicts with the state of the thing it names (a finished job)."""


class BadNameError(ParamError):
    """A name in a path or a field is not a safe name (``../../etc/passwd``)."""


class JobCancelledError(SkyQueryError, RuntimeError):
    """A running job was cancelled; raised inside the job to stop it."""


#: The HTTP status of each SkyQueryError family, most specific first.
STATUS_OF: tuple[tuple[type[BaseException], int], ...] = (
    (AuthError, 401),
    (NotFoundError, 404),
    (FlightConflictError, 409),
    (ConflictError, 409),
    (PayloadTooLargeError, 413),
    (ProgramError, 422),
    (StoreError, 500),
    (SkyQueryError, 422),
)


def status_of(exc: BaseException) -> int:
    """The HTTP status for a SkyQuery error (422 for an unlisted input fault)."""
    for cls, status in STATUS_OF:
        if isinstance(exc, cls):
            return status
    return 500


def error_response(
    status: int, message: str, headers: dict[str, str] | None = None
) -> JSONResponse:
    """The one error shape: ``{"ok": false, "error": message, "status": status}``."""
    return JSONResponse(
        {"ok": False, "error": message, "status": status}, status_code=status, headers=headers
    )


def _one_line(text: str) -> str:
    return " ".join(text.split()) if text else ""


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        loc = ".".join(str(p) for p in err.get("loc", ()))
        parts.append(f"{loc}: {err.get('msg', 'invalid')}" if loc else str(err.get("msg")))
    more = len(exc.errors()) - 3
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


def install_handlers(app: FastAPI) -> None:
    """Make every error response of ``app`` the one JSON shape."""

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"expected a known route or file, got {request.method} {request.url.path}"
        elif exc.status_code == 405:
            detail = f"expected another method for {request.url.path}, got {request.method}"
        return error_response(exc.status_code, _one_line(detail), getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        return error_response(422, _one_line(_validation_message(exc)))

    @app.exception_handler(SkyQueryError)
    async def _skyquery(request: Request, exc: SkyQueryError) -> JSONResponse:
        status = status_of(exc)
        headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
        # A ProgramError's str() has the caret lines; the error field is its first line.
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return error_response(status, _one_line(text), headers)

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return error_response(
            500, f"internal error ({type(exc).__name__}) on {request.url.path}: this is a bug"
        )
