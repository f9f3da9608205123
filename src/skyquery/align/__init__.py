"""Frame alignment: the paper's fast method (SIFT + LK + stable/global groups) and baselines."""

from skyquery.align.baselines import DirectGeoRef as DirectGeoRef
from skyquery.align.baselines import OrthoimageSIFT as OrthoimageSIFT
from skyquery.align.fast import FastAligner as FastAligner
from skyquery.align.global_ import GlobalGroups as GlobalGroups
from skyquery.align.metrics import frame_errors_m as frame_errors_m
from skyquery.align.metrics import ground_error_m as ground_error_m
from skyquery.align.params import AlignParams as AlignParams
from skyquery.align.timing import Lane as Lane
from skyquery.align.timing import LaneTiming as LaneTiming
from skyquery.align.timing import chunk_ratio as chunk_ratio
from skyquery.align.timing import time_interleaved as time_interleaved
from skyquery.align.types import Aligner as Aligner
from skyquery.align.types import FramePose as FramePose
from skyquery.align.types import TelemetryFix as TelemetryFix
from skyquery.align.types import fixes_for_frames as fixes_for_frames
from skyquery.align.types import frames_to_columns as frames_to_columns
