"""The engine's dataframe types: Detections, Sequences, Matrix (and frame Footprints).

Each is a dataclass of parallel NumPy columns plus an open ``extra`` dict of more columns of
the same length, one module per type. They provide ``empty()``, ``concat([...])``, ``len()``
and mask or index selection (``frame[mask]``), and never change in place: selection and
concatenation return new objects. Each has Arrow (``to_arrow`` / ``from_arrow``) and GeoJSON
(``to_geojson``) exporters, and the operator outputs CSV (``to_csv``), so every operator
output can be written. :mod:`~skyquery.engine.dataframes.serialise` turns them into bytes
for the state store, and :mod:`~skyquery.engine.dataframes.diff` orders, merges and compares
versions of them.
"""

from skyquery.engine.dataframes._geojson import GEOJSON_COLUMNS as GEOJSON_COLUMNS
from skyquery.engine.dataframes.detections import Detections as Detections
from skyquery.engine.dataframes.diff import canonical as canonical
from skyquery.engine.dataframes.diff import diff as diff
from skyquery.engine.dataframes.diff import merge_runs as merge_runs
from skyquery.engine.dataframes.diff import merge_sorted as merge_sorted
from skyquery.engine.dataframes.footprints import Footprints as Footprints
from skyquery.engine.dataframes.frame import Frame as Frame
from skyquery.engine.dataframes.matrix import Matrix as Matrix
from skyquery.engine.dataframes.sequences import Sequences as Sequences
from skyquery.engine.dataframes.sequences import share_rows as share_rows
from skyquery.engine.dataframes.serialise import dump_frame as dump_frame
from skyquery.engine.dataframes.serialise import load_frame as load_frame
