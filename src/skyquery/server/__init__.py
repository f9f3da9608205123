"""The server: a REST + WebSocket API over the store, map tiles and the web UI (``docs/api.md``)."""

from skyquery.server.app import create_app as create_app
from skyquery.server.events import DroneState as DroneState
from skyquery.server.events import EventHub as EventHub
