"""Object tracking: SORT (Bewley et al. 2016), vectorised, and MOTChallenge files.

Plain NumPy columns in and out. :func:`track` runs one sequence (``skyquery track --mot``
runs it on pixel boxes); :func:`sort_flights` (``batch.py``) steps many flights at once with
the same numbers, which is what the engine's ``ObjectTracking`` operator runs on world
boxes in metres.
"""

from skyquery.engine.track.batch import overlap_pairs as overlap_pairs
from skyquery.engine.track.batch import overlap_pairs_2d as overlap_pairs_2d
from skyquery.engine.track.batch import sort_flights as sort_flights
from skyquery.engine.track.mot import MotBoxes as MotBoxes
from skyquery.engine.track.mot import format_mot_tracks as format_mot_tracks
from skyquery.engine.track.mot import parse_mot as parse_mot
from skyquery.engine.track.mot import read_mot as read_mot
from skyquery.engine.track.mot import sequence_name as sequence_name
from skyquery.engine.track.mot import write_mot_tracks as write_mot_tracks
from skyquery.engine.track.sort import FrameTracks as FrameTracks
from skyquery.engine.track.sort import SortTracker as SortTracker
from skyquery.engine.track.sort import TrackParams as TrackParams
from skyquery.engine.track.sort import Tracks as Tracks
from skyquery.engine.track.sort import associate as associate
from skyquery.engine.track.sort import iou_matrix as iou_matrix
from skyquery.engine.track.sort import track as track
