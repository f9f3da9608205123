"""Flights: the model, the flight directory, telemetry and video readers."""

from skyquery.flight.io import FlightDir as FlightDir
from skyquery.flight.io import read_flight_dir as read_flight_dir
from skyquery.flight.io import write_flight_dir as write_flight_dir
from skyquery.flight.model import CORE_COLUMNS as CORE_COLUMNS
from skyquery.flight.model import Flight as Flight
from skyquery.flight.model import FrameMeta as FrameMeta
from skyquery.flight.model import Telemetry as Telemetry
from skyquery.flight.model import TelemetrySample as TelemetrySample
