"""Change-aware object detection (§4.2 of the paper): model, stacks, training, inference.

A detector is a model directory (:mod:`skyquery.detect.registry`): the change-aware network,
its single-frame ablation, classical background subtraction, or a user's ONNX model, all
behind one interface (:class:`~skyquery.detect.infer.Detector`).
"""

from skyquery.detect.data import Annotations as Annotations
from skyquery.detect.data import read_annotations as read_annotations
from skyquery.detect.evaluate import box_ap as box_ap
from skyquery.detect.evaluate import centre_ap as centre_ap
from skyquery.detect.infer import Detector as Detector
from skyquery.detect.infer import PeakParams as PeakParams
from skyquery.detect.infer import detect_flight as detect_flight
from skyquery.detect.infer import detect_image as detect_image
from skyquery.detect.infer import load_detector as load_detector
from skyquery.detect.registry import ModelDirError as ModelDirError
from skyquery.detect.registry import ModelInfo as ModelInfo
from skyquery.detect.registry import read_model_info as read_model_info
from skyquery.detect.stack import LongTermMemory as LongTermMemory
from skyquery.detect.stack import StackParams as StackParams
from skyquery.detect.train import TrainParams as TrainParams
from skyquery.detect.train import train as train
