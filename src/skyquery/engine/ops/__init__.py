"""The built-in operators, one module per family; importing this registers them all."""

from skyquery.engine.ops.aggregate import Aggregate as Aggregate
from skyquery.engine.ops.arith import Arithmetic as Arithmetic
from skyquery.engine.ops.detection import GroundTruthParams as GroundTruthParams
from skyquery.engine.ops.detection import GroundTruthSource as GroundTruthSource
from skyquery.engine.ops.detection import ObjectDetection as ObjectDetection
from skyquery.engine.ops.import_ import Import as Import
from skyquery.engine.ops.join import Join as Join
from skyquery.engine.ops.merge import Merge as Merge
from skyquery.engine.ops.rates import ConstRates as ConstRates
from skyquery.engine.ops.rates import ForecastRates as ForecastRates
from skyquery.engine.ops.rates import TTLRates as TTLRates
from skyquery.engine.ops.select import Select as Select
from skyquery.engine.ops.thin import Thin as Thin
from skyquery.engine.ops.to_matrix import ToMatrix as ToMatrix
from skyquery.engine.ops.tracking import ObjectTracking as ObjectTracking
