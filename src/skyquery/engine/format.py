"""Canonical source text for a syntax tree, and a stable textual dump of trees and names.

:func:`format_program` writes one statement per line, single-quoted strings, one space around
binary operators, ``key=value`` keywords, and only the parentheses that precedence needs.
``parse_program(format_program(p)) == p`` for every tree (spans aside), and formatting is a
fixed point: formatting the parse of formatted text gives the same text. Comments are not part
of the tree, so formatting drops them.
"""

from __future__ import annotations

from skyquery.engine import ast
from skyquery.engine.project import Project

# Binding strength, loosest first; an atom binds tightest.
_OR, _AND, _NOT, _CMP, _ADD, _MUL, _NEG, _ATOM = range(1, 9)
_BINARY = {"or": _OR, "and": _AND, "+": _ADD, "-": _ADD, "*": _MUL, "/": _MUL}
_STRING_ESCAPES = {"\\": "\\\\", "'": "\\'", "\n": "\\n", "\r": "\\r", "\t": "\\t"}


def format_program(program: ast.Program) -> str:
    """Canonical text of ``program``: one statement per line, ending with a line break.

    Examples
    --------
    >>> from skyquery.engine.parse import parse_program
    >>> print(format_program(parse_program("x=F( a,func = Sum )>0 # note")), end="")
    x = F(a, func=Sum) > 0
    """
    return "".join(format_statement(s) + "\n" for s in program.statements)


def format_statement(stmt: ast.Assign) -> str:
    """Canonical text of one statement, without a line break."""
    return f"{', '.join(stmt.targets)} = {format_expr(stmt.value)}"


def format_expr(expr: ast.Expr) -> str:
    """Canonical text of one expression.

    Examples
    --------
    >>> format_expr(ast.BinOp("*", ast.Name("roads"),
    ...             ast.BinOp("-", ast.Number(1), ast.Name("crosswalks"))))
    'roads * (1 - crosswalks)'
    """
    return _fmt(expr, 0)


def _prec(expr: ast.Expr) -> int:
    if isinstance(expr, ast.BinOp | ast.BoolOp):
        return _BINARY[expr.op]
    if isinstance(expr, ast.Compare):
        return _CMP
    if isinstance(expr, ast.Unary):
        return _NOT if expr.op == "not" else _NEG
    return _ATOM


def _fmt(expr: ast.Expr, need: int) -> str:
    text = _fmt_bare(expr)
    return f"({text})" if _prec(expr) < need else text


def _fmt_bare(expr: ast.Expr) -> str:
    if isinstance(expr, ast.Name):
        return expr.id
    if isinstance(expr, ast.Number):
        return repr(expr.value)
    if isinstance(expr, ast.String):
        return "'" + "".join(_STRING_ESCAPES.get(c, c) for c in expr.value) + "'"
    if isinstance(expr, ast.Call):
        parts = [_fmt(a, 0) for a in expr.args]
        parts += [f"{k}={_fmt(v, 0)}" for k, v in expr.kwargs]
        return f"{expr.func}({', '.join(parts)})"
    if isinstance(expr, ast.Unary):
        if expr.op == "not":
            return f"not {_fmt(expr.operand, _NOT)}"
        return f"-{_fmt(expr.operand, _NEG)}"
    if isinstance(expr, ast.Compare):
        # Comparisons do not chain, so both sides must bind tighter.
        return f"{_fmt(expr.left, _CMP + 1)} {expr.op} {_fmt(expr.right, _CMP + 1)}"
    # Left-associative binary operators: the right side must bind strictly tighter.
    p = _BINARY[expr.op]
    return f"{_fmt(expr.left, p)} {expr.op} {_fmt(expr.right, p + 1)}"


# ------------------------------------------------------------------------- dumps


def _where(span: ast.Span) -> str:
    return f"{span.line}:{span.col}-{span.end_line}:{span.end_col}"


def dump_expr(expr: ast.Expr, indent: int = 0, spans: bool = True) -> list[str]:
    """A stable, indented, one-node-per-line dump of ``expr`` (for golden files and tests)."""
    pad = "  " * indent
    at = f" @{_where(expr.span)}" if spans else ""
    if isinstance(expr, ast.Name):
        return [f"{pad}Name {expr.id}{at}"]
    if isinstance(expr, ast.Number):
        return [f"{pad}Number {type(expr.value).__name__} {expr.value!r}{at}"]
    if isinstance(expr, ast.String):
        return [f"{pad}String {expr.value!r}{at}"]
    if isinstance(expr, ast.Call):
        lines = [f"{pad}Call {expr.func}{at}"]
        for a in expr.args:
            lines += dump_expr(a, indent + 1, spans)
        for i, (k, v) in enumerate(expr.kwargs):
            kat = f" @{_where(expr.keyword_spans[i])}" if spans and expr.keyword_spans else ""
            lines.append(f"{pad}  keyword {k}{kat}")
            lines += dump_expr(v, indent + 2, spans)
        return lines
    lines = [f"{pad}{type(expr).__name__} {expr.op}{at}"]
    for child in ast.children(expr):
        lines += dump_expr(child, indent + 1, spans)
    return lines


def dump_program(program: ast.Program, spans: bool = True) -> str:
    """A stable textual dump of a whole program's tree, one node per line.

    Examples
    --------
    >>> from skyquery.engine.parse import parse_program
    >>> print(dump_program(parse_program("x = -a", "t.sky")), end="")
    Program t.sky
      Assign x @1:1-1:7
        Unary - @1:5-1:7
          Name a @1:6-1:7
    """
    lines = [f"Program {program.source_name}"]
    for stmt in program.statements:
        at = f" @{_where(stmt.span)}" if spans else ""
        lines.append(f"  Assign {', '.join(stmt.targets)}{at}")
        lines += dump_expr(stmt.value, 2, spans)
    return "\n".join(lines) + "\n"


def dump_names(project: Project, program: int) -> str:
    """What each name use in one program of ``project`` refers to, one use per line.

    A ``dataframe`` use shows the defining statement as ``file:line:col``; the others show
    their kind only.
    """
    lines = [f"Names {project.programs[program].source_name}"]
    for use in project.uses:
        if use.program != program:
            continue
        where = f"{use.span.line}:{use.span.col}"
        if use.definition is None:
            lines.append(f"  {where} {use.name} -> {use.kind}")
            continue
        d = use.definition
        prog = project.programs[d.program]
        stmt = prog.statements[d.statement]
        lines.append(
            f"  {where} {use.name} -> dataframe {prog.source_name}:{stmt.span.line}:"
            f"{stmt.span.col} ({', '.join(stmt.targets)})"
        )
    return "\n".join(lines) + "\n"
