"""The store: a DuckDB catalog per project, ingest of flights, and GeoJSON/GeoParquet/CSV export."""

from skyquery.store.catalog import Catalog as Catalog
from skyquery.store.catalog import FlightRecord as FlightRecord
from skyquery.store.catalog import MediaInfo as MediaInfo
from skyquery.store.export import GeoRows as GeoRows
from skyquery.store.export import export_rows as export_rows
from skyquery.store.export import export_table as export_table
from skyquery.store.ingest import IngestParams as IngestParams
from skyquery.store.ingest import IngestResult as IngestResult
from skyquery.store.ingest import PreparedIngest as PreparedIngest
from skyquery.store.ingest import commit_ingest as commit_ingest
from skyquery.store.ingest import flight_from_video as flight_from_video
from skyquery.store.ingest import ingest_flight as ingest_flight
from skyquery.store.ingest import ingest_flight_dir as ingest_flight_dir
from skyquery.store.ingest import prepare_flight as prepare_flight
from skyquery.store.ingest import prepare_flight_dir as prepare_flight_dir
