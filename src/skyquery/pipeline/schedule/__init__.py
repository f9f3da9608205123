"""The city-scale scheduling simulation (paper §6.3): policies, re-routing and errors."""

from skyquery.pipeline.schedule.experiment import POLICIES as POLICIES
from skyquery.pipeline.schedule.experiment import ExperimentParams as ExperimentParams
from skyquery.pipeline.schedule.experiment import ExperimentResult as ExperimentResult
from skyquery.pipeline.schedule.experiment import RatioResult as RatioResult
from skyquery.pipeline.schedule.experiment import drones_needed as drones_needed
from skyquery.pipeline.schedule.experiment import drones_ratio as drones_ratio
from skyquery.pipeline.schedule.experiment import error_table as error_table
from skyquery.pipeline.schedule.experiment import plot as plot
from skyquery.pipeline.schedule.experiment import run_experiment as run_experiment
from skyquery.pipeline.schedule.program import OBJECTIVES as OBJECTIVES
from skyquery.pipeline.schedule.program import ScheduleProgram as ScheduleProgram
from skyquery.pipeline.schedule.sim import ScheduleParams as ScheduleParams
from skyquery.pipeline.schedule.sim import SimResult as SimResult
from skyquery.pipeline.schedule.sim import mean_abs_error as mean_abs_error
from skyquery.pipeline.schedule.sim import simulate as simulate
from skyquery.pipeline.schedule.truth import GroundTruth as GroundTruth
from skyquery.pipeline.schedule.truth import SeriesTruth as SeriesTruth
from skyquery.pipeline.schedule.truth import SyntheticCityParams as SyntheticCityParams
from skyquery.pipeline.schedule.truth import from_parking_city as from_parking_city
from skyquery.pipeline.schedule.truth import synthetic_city as synthetic_city
