"""Telemetry readers: DJI SRT, SkyQuery / DJI flight-log CSV, GPX and photo EXIF.

One module per format; :data:`FORMATS` (in :mod:`.formats`) is the table of
them, one row each, that :func:`read_telemetry` and ``skyquery telemetry`` read.

Every reader returns :class:`skyquery.flight.model.Telemetry`: ``t`` in Unix
seconds (UTC), WGS84 ``lon``/``lat``, ``alt_m`` above take-off, ``yaw_deg``
clockwise from north (NaN when unknown) and the format's numeric extras.
:func:`read_telemetry` picks the reader. Files without dates give
``Telemetry.clock == "relative"``; :func:`resolve_clock` anchors them.
"""

from skyquery.flight.telemetry.clock import ClockStart as ClockStart
from skyquery.flight.telemetry.clock import date_from_name as date_from_name
from skyquery.flight.telemetry.clock import find_start as find_start
from skyquery.flight.telemetry.clock import parse_start as parse_start
from skyquery.flight.telemetry.clock import resolve_clock as resolve_clock
from skyquery.flight.telemetry.csv import read_csv as read_csv
from skyquery.flight.telemetry.csv import read_dji_log_csv as read_dji_log_csv
from skyquery.flight.telemetry.csv import read_telemetry_csv as read_telemetry_csv
from skyquery.flight.telemetry.csv import write_csv as write_csv
from skyquery.flight.telemetry.exif import PhotoTelemetry as PhotoTelemetry
from skyquery.flight.telemetry.exif import read_exif as read_exif
from skyquery.flight.telemetry.exif import read_photos as read_photos
from skyquery.flight.telemetry.formats import FORMATS as FORMATS
from skyquery.flight.telemetry.formats import TelemetryFormat as TelemetryFormat
from skyquery.flight.telemetry.formats import format_names as format_names
from skyquery.flight.telemetry.formats import register_format as register_format
from skyquery.flight.telemetry.gpx import read_gpx as read_gpx
from skyquery.flight.telemetry.read import detect_format as detect_format
from skyquery.flight.telemetry.read import read_telemetry as read_telemetry
from skyquery.flight.telemetry.srt import SrtTelemetry as SrtTelemetry
from skyquery.flight.telemetry.srt import parse_srt as parse_srt
from skyquery.flight.telemetry.srt import read_srt as read_srt
