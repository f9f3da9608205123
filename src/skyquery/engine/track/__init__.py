"""Object tracking: SORT (Bewley et al. 2016), vectorised, and MOTChallenge files.

Plain NumPy columns in and out; the engine's ``ObjectTracking`` operator wraps
:func:`track` on world boxes in metres, and ``skyquery track --mot`` runs it on pixel boxes.
"""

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
