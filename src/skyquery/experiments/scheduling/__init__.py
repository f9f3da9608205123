"""The paper's city-scale scheduling experiment (§6.3): the city, the truth, the simulation.

It runs ``examples/programs/scheduling.sky`` through the planner on the drones' observations
(:mod:`~skyquery.experiments.scheduling.planned`); results are in docs/scheduling.md.
"""

from skyquery.experiments.scheduling.experiment import POLICIES as POLICIES
from skyquery.experiments.scheduling.experiment import ExperimentParams as ExperimentParams
from skyquery.experiments.scheduling.experiment import ExperimentResult as ExperimentResult
from skyquery.experiments.scheduling.experiment import RatioResult as RatioResult
from skyquery.experiments.scheduling.experiment import drones_needed as drones_needed
from skyquery.experiments.scheduling.experiment import drones_ratio as drones_ratio
from skyquery.experiments.scheduling.experiment import error_table as error_table
from skyquery.experiments.scheduling.experiment import plot as plot
from skyquery.experiments.scheduling.experiment import run_experiment as run_experiment
from skyquery.experiments.scheduling.program import OBJECTIVES as OBJECTIVES
from skyquery.experiments.scheduling.program import ScheduleProgram as ScheduleProgram
from skyquery.experiments.scheduling.sim import ScheduleParams as ScheduleParams
from skyquery.experiments.scheduling.sim import SimResult as SimResult
from skyquery.experiments.scheduling.sim import mean_abs_error as mean_abs_error
from skyquery.experiments.scheduling.sim import simulate as simulate
from skyquery.experiments.scheduling.truth import GroundTruth as GroundTruth
from skyquery.experiments.scheduling.truth import SeriesTruth as SeriesTruth
from skyquery.experiments.scheduling.truth import SyntheticCityParams as SyntheticCityParams
from skyquery.experiments.scheduling.truth import from_parking_city as from_parking_city
from skyquery.experiments.scheduling.truth import synthetic_city as synthetic_city
