"""Parse DSL source text into :mod:`skyquery.engine.ast` trees, with readable syntax errors.

The grammar is ``grammar.lark`` beside this module (lark, LALR(1)). Lark's own exceptions
never escape: each one becomes a :class:`~skyquery.errors.ProgramSyntaxError` that says what
was expected and what was found, with a caret under the fault. Name resolution across the
programs of a project lives in :mod:`skyquery.engine.project`.
"""

from __future__ import annotations

import math
from functools import cache
from importlib.resources import files
from typing import NoReturn, cast

from lark import Lark, Token, Tree
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from skyquery.engine import ast
from skyquery.engine.diagnostics import source_line
from skyquery.errors import ProgramSyntaxError

#: Deepest nesting of parentheses or operators that a program may use.
MAX_DEPTH = 100

_ESCAPES = {"\\": "\\", "'": "'", '"': '"', "n": "\n", "r": "\r", "t": "\t"}
_OPERAND_END = frozenset({"NAME", "NUMBER", "STRING", "RPAR"})


@cache
def _lark() -> Lark:
    grammar = files("skyquery.engine").joinpath("grammar.lark").read_text(encoding="utf-8")
    return Lark(
        grammar,
        parser="lalr",
        lexer="basic",
        propagate_positions=True,
        maybe_placeholders=False,
    )


def parse_program(text: str, source_name: str = "<string>") -> ast.Program:
    """Parse one program.

    Parameters
    ----------
    text
        The program source. The last line needs no line break.
    source_name
        The name that diagnostics show (usually the file name).

    Returns
    -------
    Program
        One :class:`~skyquery.engine.ast.Assign` per statement, in order.

    Raises
    ------
    ProgramSyntaxError
        The text does not follow the grammar; the message shows the line and a caret.

    Examples
    --------
    >>> p = parse_program("raw = ToMatrix(parked, Count, 64)")
    >>> p.statements[0].value.func
    'ToMatrix'
    """
    return _Builder(text, source_name).build()


class _Builder:
    """Turns one source text into a Program; knows the text for error messages."""

    def __init__(self, text: str, source_name: str) -> None:
        self.text = text if text.endswith("\n") else text + "\n"
        self.source_name = source_name

    def error(
        self, message: str, line: int, col: int, hint: str | None = None
    ) -> ProgramSyntaxError:
        return ProgramSyntaxError(
            message,
            source_name=self.source_name,
            line=line,
            col=col,
            source_line=source_line(self.text, line),
            hint=hint,
        )

    def build(self) -> ast.Program:
        tokens = self._lex()
        self._check_depth(tokens)
        try:
            tree = _lark().parse(self.text)
        except UnexpectedToken as e:
            raise self._unexpected(e, tokens) from None
        except UnexpectedInput as e:  # pragma: no cover - the lexer ran already
            raise self.error(
                "expected a valid program, found an unreadable one", e.line, e.column
            ) from None
        except LarkError as e:  # pragma: no cover - defensive: never leak lark's exceptions
            raise self.error(
                f"expected a valid program, found a parser failure ({e})", 1, 1
            ) from None
        stmts = tuple(self._statement(t) for t in tree.children if isinstance(t, Tree))
        return ast.Program(stmts, self.source_name)

    # ---------------------------------------------------------------- lexing and errors

    def _lex(self) -> list[Token]:
        try:
            return list(_lark().lex(self.text))
        except UnexpectedCharacters as e:
            raise self._bad_character(e) from None

    def _bad_character(self, e: UnexpectedCharacters) -> ProgramSyntaxError:
        ch = self.text[e.pos_in_stream] if e.pos_in_stream is not None else e.char
        if ch in "'\"":
            return self.error(
                f"expected a closing {ch} to end the string, found end of line",
                e.line,
                e.column,
                hint="a string ends on the line where it starts",
            )
        nxt = (
            self.text[e.pos_in_stream + 1 : e.pos_in_stream + 2]
            if e.pos_in_stream is not None
            else ""
        )
        if ch == "!" and nxt == "=":
            return self.error(
                "expected a comparison among < <= > >= ==, found '!='",
                e.line,
                e.column,
                hint="write 'not (a == b)'",
            )
        return self.error(
            f"expected a name, number, string, operator or comment, found character {ch!r}",
            e.line,
            e.column,
        )

    def _check_depth(self, tokens: list[Token]) -> None:
        depth = 0
        for tok in tokens:
            if tok.type == "LPAR":
                depth += 1
                if depth > MAX_DEPTH:
                    raise self.error(
                        f"expected at most {MAX_DEPTH} nested parentheses, found more",
                        tok.line or 1,
                        tok.column or 1,
                    )
            elif tok.type == "RPAR":
                depth = max(depth - 1, 0)
            elif tok.type == "_NL":
                depth = 0

    def _unexpected(self, e: UnexpectedToken, tokens: list[Token]) -> ProgramSyntaxError:
        tok: Token = e.token
        expected = set(e.expected or ())
        idx = next(
            (i for i, t in enumerate(tokens) if t.start_pos == tok.start_pos),
            len(tokens),
        )
        prev = tokens[idx - 1] if idx > 0 else None
        opens: list[Token] = []
        for t in tokens[:idx]:
            if t.type == "LPAR":
                opens.append(t)
            elif t.type == "RPAR" and opens:
                opens.pop()
            elif t.type == "_NL":
                opens.clear()
        found = _describe(tok)
        at_end = tok.type in ("_NL", "$END")
        if at_end and prev is not None and prev.type != "_NL":
            line, col = prev.end_line or 1, prev.end_column or 1
        else:
            line, col = tok.line or 1, tok.column or 1
        operand_end = prev is not None and prev.type in _OPERAND_END
        # LALR merges states, so lark's expected set is too wide to say where we are; the
        # tokens of the statement so far and the open parentheses say it exactly.
        start = max((i for i, t in enumerate(tokens[:idx]) if t.type == "_NL"), default=-1)
        assigned = any(t.type == "EQUAL" for t in tokens[start + 1 : idx])
        hint: str | None = None
        if at_end and opens:
            hint = f"the '(' at {opens[-1].line}:{opens[-1].column} is never closed"
        elif tok.type == "RPAR" and not opens:
            hint = "this ')' has no matching '('"
        elif tok.type == "EQUAL" and operand_end:
            hint = "'=' assigns; write '==' to compare"

        if prev is None or prev.type == "_NL":
            msg = f"expected a statement such as 'name = Operator(...)', found {found}"
        elif not operand_end:
            if prev.type == "LPAR" and _opens_call(tokens, prev):
                msg = f"expected an argument or ')' after '(', found {found}"
            elif prev.type == "COMMA" and not assigned:
                msg = f"expected a dataframe name after ',', found {found}"
            elif prev.type == "COMMA":
                msg = f"expected an argument after ',', found {found}"
            else:
                msg = f"expected an expression after '{prev.value}', found {found}"
        elif not assigned:
            msg = f"expected '=' after the assigned name '{prev.value}', found {found}"
        elif tok.type == "COMP_OP" and "COMP_OP" not in expected:
            msg = f"expected 'and' or 'or' between two comparisons, found {found}"
            hint = "comparisons do not chain; write 'a < b and b < c'"
        elif opens and _opens_call(tokens, opens[-1]):
            msg = f"expected ')' or ',' after argument, found {found}"
        elif opens:
            msg = f"expected ')' after expression, found {found}"
        else:
            msg = f"expected an operator or end of line after the expression, found {found}"
        return self.error(msg, line, col, hint)

    # ---------------------------------------------------------------- tree to AST

    def _span(self, node: Tree | Token) -> ast.Span:
        if isinstance(node, Token):
            return ast.Span(
                node.line or 0, node.column or 0, node.end_line or 0, node.end_column or 0
            )
        m = node.meta
        return ast.Span(m.line, m.column, m.end_line, m.end_column)

    def _statement(self, tree: Tree) -> ast.Assign:
        targets_tree, _eq, value = tree.children
        names = [
            t
            for t in cast(Tree, targets_tree).children
            if isinstance(t, Token) and t.type == "NAME"
        ]
        seen: set[str] = set()
        for tok in names:
            if not (tok.value[0].islower() or tok.value[0] == "_"):
                raise self.error(
                    f"expected a dataframe name starting with a lowercase letter or '_', "
                    f"found {tok.value!r}",
                    tok.line or 1,
                    tok.column or 1,
                    hint="capitalised names are operators and symbols such as Video or Count",
                )
            if tok.value in seen:
                raise self.error(
                    f"expected distinct names left of '=', found {tok.value!r} twice",
                    tok.line or 1,
                    tok.column or 1,
                )
            seen.add(tok.value)
        return ast.Assign(
            tuple(t.value for t in names),
            self._expr(value, 0),
            span=self._span(tree),
            target_spans=tuple(self._span(t) for t in names),
        )

    def _expr(self, node: Tree | Token, depth: int) -> ast.Expr:
        if depth >= MAX_DEPTH:
            span = self._span(node)
            raise self.error(
                f"expected an expression nested at most {MAX_DEPTH} levels deep, "
                "found a deeper one",
                span.line,
                span.col,
            )
        if isinstance(node, Token):  # pragma: no cover - every atom is wrapped in a rule
            raise self.error(f"expected an expression, found {_describe(node)}", 1, 1)
        kind, kids, span = node.data, node.children, self._span(node)
        d = depth + 1
        if kind == "name":
            return ast.Name(str(kids[0]), span=span)
        if kind == "number":
            return ast.Number(self._number(kids[0]), span=span)
        if kind == "string":
            return ast.String(self._string(kids[0]), span=span)
        if kind == "group":
            return self._expr(kids[1], depth)  # parentheses add no node
        if kind == "unary":
            return ast.Unary(str(kids[0]), self._expr(kids[1], d), span=span)
        if kind in ("binop", "compare", "boolop"):
            op, left, right = str(kids[1]), self._expr(kids[0], d), self._expr(kids[2], d)
            if kind == "binop":
                return ast.BinOp(op, left, right, span=span)
            if kind == "compare":
                return ast.Compare(op, left, right, span=span)
            return ast.BoolOp(op, left, right, span=span)
        if kind == "call":
            return self._call(node, d)
        raise self.error(
            f"expected an expression, found {kind}", span.line, span.col
        )  # pragma: no cover

    def _call(self, node: Tree, depth: int) -> ast.Call:
        func = str(node.children[0])
        args: list[ast.Expr] = []
        kwargs: list[tuple[str, ast.Expr]] = []
        kw_spans: list[ast.Span] = []
        for child in node.children[2:]:
            if isinstance(child, Token):
                continue
            if child.data == "kwarg":
                key_tok = cast(Token, child.children[0])
                if any(k == key_tok.value for k, _ in kwargs):
                    raise self.error(
                        f"expected each keyword once in a call to {func}, "
                        f"found {key_tok.value!r} twice",
                        key_tok.line or 1,
                        key_tok.column or 1,
                    )
                kwargs.append((key_tok.value, self._expr(child.children[2], depth)))
                kw_spans.append(self._span(key_tok))
            else:
                if kwargs:
                    span = self._span(child)
                    raise self.error(
                        f"expected only keyword arguments after {kwargs[-1][0]}=..., "
                        "found a positional argument",
                        span.line,
                        span.col,
                    )
                args.append(self._expr(child, depth))
        return ast.Call(
            func,
            tuple(args),
            tuple(kwargs),
            span=self._span(node),
            keyword_spans=tuple(kw_spans),
        )

    def _number(self, node: Tree | Token) -> int | float:
        tok = cast(Token, node)
        text = tok.value
        try:
            value: int | float = float(text) if any(c in text for c in ".eE") else int(text)
        except ValueError:
            self._fail_number(tok, "a number of at most 4300 digits")
        if isinstance(value, float) and math.isinf(value):
            self._fail_number(tok, "a finite number")
        return value

    def _fail_number(self, tok: Token, what: str) -> NoReturn:
        shown = tok.value if len(tok.value) <= 20 else tok.value[:17] + "..."
        raise self.error(f"expected {what}, found {shown!r}", tok.line or 1, tok.column or 1)

    def _string(self, node: Tree | Token) -> str:
        tok = cast(Token, node)
        body = tok.value[1:-1]
        if "\\" not in body:
            return body
        out: list[str] = []
        i = 0
        while i < len(body):
            c = body[i]
            if c != "\\":
                out.append(c)
                i += 1
                continue
            esc = body[i + 1]
            if esc not in _ESCAPES:
                raise self.error(
                    "expected an escape among \\\\ \\' \\\" \\n \\r \\t in a string, "
                    f"found '\\{esc}'",
                    tok.line or 1,
                    (tok.column or 1) + 1 + i,
                )
            out.append(_ESCAPES[esc])
            i += 2
        return "".join(out)


def _opens_call(tokens: list[Token], lpar: Token) -> bool:
    i = next(i for i, t in enumerate(tokens) if t is lpar)
    return i > 0 and tokens[i - 1].type == "NAME"


def _describe(tok: Token) -> str:
    if tok.type == "_NL":
        return "end of line"
    if tok.type == "$END":
        return "end of input"
    if tok.type == "NUMBER":
        return f"number {tok.value}"
    if tok.type == "STRING":
        return f"string {tok.value}"
    return f"'{tok.value}'"
