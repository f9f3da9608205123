"""The analytics engine: the DSL front end (grammar, parser, syntax tree, diagnostics).

Operators, dataframes and execution arrive with the planner; they read the trees and the
name resolution that :func:`parse_project` produces.
"""

from skyquery.engine import ast as ast
from skyquery.engine.diagnostics import format_diagnostic as format_diagnostic
from skyquery.engine.diagnostics import suggest as suggest
from skyquery.engine.format import dump_names as dump_names
from skyquery.engine.format import dump_program as dump_program
from skyquery.engine.format import format_expr as format_expr
from skyquery.engine.format import format_program as format_program
from skyquery.engine.parse import parse_program as parse_program
from skyquery.engine.project import BUILTINS as BUILTINS
from skyquery.engine.project import Definition as Definition
from skyquery.engine.project import NameUse as NameUse
from skyquery.engine.project import Project as Project
from skyquery.engine.project import load_project as load_project
from skyquery.engine.project import parse_project as parse_project
