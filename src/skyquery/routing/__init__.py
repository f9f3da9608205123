"""Routing: the prize-collecting VRP that sends idle drones where the priorities are."""

from skyquery.routing.backends import SOLVERS as SOLVERS
from skyquery.routing.backends import RouteParams as RouteParams
from skyquery.routing.instances import OrienteeringInstance as OrienteeringInstance
from skyquery.routing.instances import read_instance as read_instance
from skyquery.routing.instances import read_top as read_top
from skyquery.routing.instances import read_tsiligirides as read_tsiligirides
from skyquery.routing.problem import Cells as Cells
from skyquery.routing.problem import Drone as Drone
from skyquery.routing.problem import Plan as Plan
from skyquery.routing.problem import Route as Route
from skyquery.routing.problem import RoutingProblem as RoutingProblem
from skyquery.routing.solve import plan_cell_ids as plan_cell_ids
from skyquery.routing.solve import solve as solve
