"""What the route modules share: the server's context and the token dependency."""

from __future__ import annotations

from fastapi import Depends, Request

from skyquery.server.auth import require_token
from skyquery.server.context import ServerContext
from skyquery.server.tiles import TileRenderer

#: The dependencies of a mutating route.
AUTH = [Depends(require_token)]


def server(request: Request) -> ServerContext:
    """The app's :class:`ServerContext`."""
    ctx: ServerContext = request.app.state.server
    return ctx


def tiles(request: Request) -> TileRenderer:
    """The app's tile renderer."""
    r: TileRenderer = request.app.state.tiles
    return r
