"""Frame alignment: the paper's fast method (SIFT + LK + stable/global groups) and baselines."""

from skyquery.align.baselines import DirectGeoRef as DirectGeoRef
from skyquery.align.baselines import OrthoimageSIFT as OrthoimageSIFT
from skyquery.align.fast import FastAligner as FastAligner
from skyquery.align.frames_table import FramesTable as FramesTable
from skyquery.align.global_ import GlobalGroups as GlobalGroups
from skyquery.align.metrics import frame_errors_m as frame_errors_m
from skyquery.align.metrics import ground_error_m as ground_error_m
from skyquery.align.params import AlignParams as AlignParams
from skyquery.align.types import Aligner as Aligner
from skyquery.align.types import FramePose as FramePose
from skyquery.align.types import TelemetryFix as TelemetryFix
from skyquery.align.types import fixes_for_frames as fixes_for_frames
