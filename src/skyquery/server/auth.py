"""The server's token: every mutating route requires ``Authorization: Bearer <token>``.

The token is ``$SKYQUERY_TOKEN`` when set, else a random one made at start
(:func:`resolve_token`). Reads need no token. :func:`require_token` is the dependency the
mutating routers carry; it runs before the request body is read, so an unauthenticated
upload writes nothing.
"""

from __future__ import annotations

import hmac
import os
import secrets

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from skyquery.errors import ParamError
from skyquery.server.errors import AuthError

#: The environment variable that sets the token.
TOKEN_ENV = "SKYQUERY_TOKEN"

_bearer = HTTPBearer(auto_error=False, description="The token printed by `skyquery serve`.")


def resolve_token(env: dict[str, str] | None = None) -> tuple[str, bool]:
    """``(token, generated)``: ``$SKYQUERY_TOKEN`` when set (non-empty), else a new one."""
    value = (os.environ if env is None else env).get(TOKEN_ENV, "")
    if value:
        check_token(value)
        return value, False
    return secrets.token_urlsafe(24), True


def check_token(token: str) -> str:
    """``token`` when it is usable (8 to 256 printable ASCII characters, no spaces)."""
    if not (8 <= len(token) <= 256) or not all(33 <= ord(c) < 127 for c in token):
        raise ParamError(
            f"expected a token of 8 to 256 printable ASCII characters without spaces, got "
            f"{len(token)} characters"
        )
    return token


def token_matches(given: str | None, token: str) -> bool:
    """Whether ``given`` is the token (in constant time)."""
    return given is not None and hmac.compare_digest(given.encode(), token.encode())


def require_token(
    request: Request, creds: HTTPAuthorizationCredentials | None = Depends(_bearer)
) -> None:
    """The dependency of every mutating route: 401 unless the bearer token is the server's."""
    if creds is None:
        raise AuthError("expected the header 'Authorization: Bearer <token>', got none")
    if not token_matches(creds.credentials, request.app.state.server.token):
        raise AuthError(
            "expected the server's token in 'Authorization: Bearer <token>', got another one"
        )
