"""The REST and WebSocket routes, one module per resource (``docs/api.md``)."""

from fastapi import APIRouter

from skyquery.server.api.dataframes import router as _dataframes
from skyquery.server.api.drones import router as _drones
from skyquery.server.api.flights import router as _flights
from skyquery.server.api.health import router as _health
from skyquery.server.api.jobs import router as _jobs
from skyquery.server.api.programs import router as _programs
from skyquery.server.api.regions import router as _regions
from skyquery.server.api.tiles import router as _tiles
from skyquery.server.api.ws import router as _ws

#: Every router of the API, in the order the OpenAPI spec lists them.
ROUTERS: tuple[APIRouter, ...] = (
    _health, _regions, _flights, _programs, _jobs, _dataframes, _drones, _tiles, _ws,
)  # fmt: skip
