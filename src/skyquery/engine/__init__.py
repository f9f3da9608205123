"""The analytics engine: the DSL, the dataframe types, the operators, the planner, execution.

A project of programs is parsed (:func:`parse_project`), planned and type-checked
(:func:`plan_project`), then run one batch (flight) at a time by an :class:`Executor` over a
:class:`RunContext` that supplies detections, footprints and operator state.
"""

from skyquery.engine import ast as ast
from skyquery.engine.context import MemoryContext as MemoryContext
from skyquery.engine.context import RunContext as RunContext
from skyquery.engine.dataframes import Detections as Detections
from skyquery.engine.dataframes import Matrix as Matrix
from skyquery.engine.dataframes import Sequences as Sequences
from skyquery.engine.diagnostics import format_diagnostic as format_diagnostic
from skyquery.engine.diagnostics import suggest as suggest
from skyquery.engine.execute import Executor as Executor
from skyquery.engine.execute import run_plan as run_plan
from skyquery.engine.format import dump_names as dump_names
from skyquery.engine.format import dump_program as dump_program
from skyquery.engine.format import format_expr as format_expr
from skyquery.engine.format import format_program as format_program
from skyquery.engine.parse import parse_program as parse_program
from skyquery.engine.plan import PlanParams as PlanParams
from skyquery.engine.plan import plan_project as plan_project
from skyquery.engine.project import BUILTINS as BUILTINS
from skyquery.engine.project import Definition as Definition
from skyquery.engine.project import NameUse as NameUse
from skyquery.engine.project import Project as Project
from skyquery.engine.project import load_project as load_project
from skyquery.engine.project import parse_project as parse_project
from skyquery.engine.registry import operator as operator
