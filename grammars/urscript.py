"""pyparsing grammar for the Universal Robots URScript subset demo2prog emits.

The subset: `def name(params):` ... `end` (nested for sub-programs and the gripper's
helper functions), assignments `[global|local] name = expr`, calls `f(args, key=value)`,
`while cond:` ... `end`, `if cond:` ... `elif` ... `else:` ... `end`, `return [expr]`, and
comments. Statements end at the end of their line. Expressions are numbers, True/False,
strings, poses `p[...]`, lists `[...]`, names, calls, subscripts `a[i]` and the operators `not - * / % + -
== != < <= > >= and or`.

A comment at the end of a statement's line is kept with the statement (demo2prog writes
the source map there); whole-line comments are statements of their own.

`parse(text)` returns the file's statements as plain dicts, each with "kind", "line" and
"col":

    {"kind": "def", "name": str, "params": [str], "body": [statement]}
    {"kind": "assign", "scope": "global"|"local"|None, "target": str, "value": expr, "comment": str|None}
    {"kind": "call", "call": call, "comment": str|None}
    {"kind": "while", "condition": expr, "body": [statement]}
    {"kind": "if", "branches": [[expr, [statement]]], "else": [statement] | None}
    {"kind": "return", "value": expr | None}
    {"kind": "halt"}
    {"kind": "comment", "text": str}
    expr: float | bool | str (a string literal) | {"name": str} | {"pose": [expr]} | [expr]
          | call | {"op": str, "args": [expr]} | {"index": [expr, expr]} (a[i])
    call: {"call": str, "args": [expr], "kwargs": {str: expr}}

A syntax error raises `pyparsing.ParseException` (its `lineno` and `col` say where).
"""

from __future__ import annotations

import pyparsing as pp

_DEFAULT_WHITESPACE = pp.ParserElement.DEFAULT_WHITE_CHARS
pp.ParserElement.set_default_whitespace_chars(" \t")  # line ends are significant: restored below

KEYWORDS = frozenset("def end if elif else while return global local and or not True False halt".split())

NAME = pp.Regex(r"[A-Za-z_][A-Za-z0-9_]*").add_condition(lambda t: t[0] not in KEYWORDS).set_name("name")
NUMBER = pp.Regex(r"-?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?").set_parse_action(lambda t: float(t[0])).set_name("number")
BOOL = (pp.Keyword("True") | pp.Keyword("False")).set_parse_action(lambda t: t[0] == "True")
STRING = pp.QuotedString('"', esc_char="\\") | pp.QuotedString("'", esc_char="\\")
COMMENT = pp.Regex(r"#[^\n]*").set_parse_action(lambda t: t[0][1:].strip())
EOL = pp.Optional(COMMENT)("comment") + pp.Suppress(pp.LineEnd())
COLON_EOL = pp.Suppress(":") + pp.Suppress(pp.Optional(COMMENT)) + pp.Suppress(pp.LineEnd())


def _kw(word: str) -> pp.Keyword:
    return pp.Suppress(pp.Keyword(word))


EXPR = pp.Forward().set_name("expression")
KWARG = pp.Group(NAME("key") + pp.Suppress(pp.Regex(r"=(?!=)")) + EXPR("value"))
ARGS = pp.Optional(pp.DelimitedList(KWARG("kwarg*") | pp.Group(EXPR)("arg*")))
CALL = pp.Group(NAME("call") + pp.Suppress("(") + ARGS + pp.Suppress(")")).set_parse_action(
    lambda t: {
        "call": t[0]["call"],
        "args": [_plain(a[0]) for a in t[0].get("arg", [])],
        "kwargs": {k["key"]: _plain(k["value"]) for k in t[0].get("kwarg", [])},
    }
)
ITEMS = pp.Group(pp.Suppress("[") + pp.Optional(pp.DelimitedList(EXPR)) + pp.Suppress("]"))
POSE = (pp.Suppress(pp.Keyword("p")) + ITEMS).set_parse_action(lambda t: {"pose": _plain(t[0])})
class _Box:
    """A list value as one token (pyparsing would splice a list into its neighbours)."""

    def __init__(self, value: list):
        self.value = value


LIST = ITEMS.copy().set_parse_action(lambda t: _Box(_plain(t[0])))
VARIABLE = NAME.copy().set_parse_action(lambda t: {"name": t[0]})
SUBSCRIPT = pp.Group(pp.Suppress("[") + EXPR + pp.Suppress("]"))
INDEXED = (pp.Group(CALL | VARIABLE) + pp.OneOrMore(SUBSCRIPT)).set_parse_action(
    lambda t: _index(_plain(t[0][0]), [_plain(k[0]) for k in t[1:]])
)
OPERAND = NUMBER | BOOL | STRING | POSE | LIST | INDEXED | CALL | VARIABLE


def _index(base, indices: list):
    for index in indices:
        base = {"index": [base, index]}
    return base


def _unary(tokens: pp.ParseResults):
    operator, operand = tokens[0], _plain(tokens[1])
    if operator == "-" and isinstance(operand, float):
        return -operand  # a negative number
    return {"op": operator, "args": [operand]}


def _left(tokens: pp.ParseResults):
    """a op b op c -> ((a op b) op c)."""
    out = _plain(tokens[0])
    for k in range(1, len(tokens), 2):
        out = {"op": tokens[k], "args": [out, _plain(tokens[k + 1])]}
    return out


def _binary(operand: pp.ParserElement, operators: pp.ParserElement) -> pp.ParserElement:
    return (operand + pp.ZeroOrMore(operators + operand)).set_parse_action(lambda t: _left(list(t)) if len(t) > 1 else None)


# Precedence, loosest last: unary - and not; * / %; + -; comparisons; and; or.
UNARY = pp.Forward()
UNARY <<= ((pp.one_of("-") | pp.Keyword("not")) + UNARY).set_parse_action(_unary) | OPERAND | (
    pp.Suppress("(") + EXPR + pp.Suppress(")")
)
PRODUCT = _binary(UNARY, pp.one_of("* / %"))
SUM = _binary(PRODUCT, pp.one_of("+ -"))
COMPARISON = _binary(SUM, pp.one_of("== != <= >= < >"))
CONJUNCTION = _binary(COMPARISON, pp.Keyword("and"))
EXPR <<= _binary(CONJUNCTION, pp.Keyword("or"))


def _located(element: pp.ParserElement, kind: str) -> pp.ParserElement:
    def locate(text: str, location: int, tokens: pp.ParseResults) -> None:
        tokens["line"] = pp.lineno(location, text)
        tokens["col"] = pp.col(location, text)
        tokens["kind"] = kind

    return pp.Group(pp.Empty().set_parse_action(locate) + element)


STATEMENT = pp.Forward().set_name("statement")
BODY = pp.Group(pp.ZeroOrMore(STATEMENT))("body")
DEF = _located(
    _kw("def") - NAME("name") + pp.Suppress("(") + pp.Group(pp.Optional(pp.DelimitedList(NAME)))("params") + pp.Suppress(")") + COLON_EOL + BODY - _kw("end") + pp.Suppress(EOL),
    "def",
)
WHILE = _located(_kw("while") - pp.Group(EXPR)("condition") + COLON_EOL + BODY - _kw("end") + pp.Suppress(EOL), "while")
BRANCH = pp.Group(pp.Group(EXPR)("condition") + COLON_EOL + BODY)
IF = _located(
    _kw("if") + pp.Group(BRANCH + pp.ZeroOrMore(_kw("elif") + BRANCH))("branches")
    + pp.Optional(_kw("else") + COLON_EOL + pp.Group(pp.ZeroOrMore(STATEMENT))("else"))
    + _kw("end") + pp.Suppress(EOL),
    "if",
)
RETURN = _located(_kw("return") + pp.Optional(pp.Group(EXPR)("value")) + EOL, "return")
ASSIGN = _located(
    pp.Optional(pp.Keyword("global") | pp.Keyword("local"))("scope") + NAME("target") + pp.Suppress(pp.Regex(r"=(?!=)")) - pp.Group(EXPR)("value") + EOL,
    "assign",
)
CALL_STATEMENT = _located(CALL("call") - EOL, "call")
HALT = _located(_kw("halt") + EOL, "halt")
COMMENT_LINE = _located(COMMENT("text") + pp.Suppress(pp.LineEnd()), "comment")
BLANK = pp.Suppress(pp.LineEnd())
STATEMENT <<= BLANK | COMMENT_LINE | DEF | WHILE | IF | RETURN | HALT | ASSIGN | CALL_STATEMENT
FILE = pp.ZeroOrMore(STATEMENT) + pp.Optional(pp.Group(CALL)("last")) + pp.StringEnd()

pp.ParserElement.set_default_whitespace_chars(_DEFAULT_WHITESPACE)


def _plain(value):
    if isinstance(value, _Box):
        return _plain(value.value)
    if isinstance(value, pp.ParseResults):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _comment(tokens: pp.ParseResults) -> str | None:
    comment = tokens.get("comment")
    if comment is None or isinstance(comment, str):
        return comment
    return comment[0] if len(comment) else None


def _statement(tokens: pp.ParseResults) -> dict:
    kind = tokens["kind"]
    out: dict = {"kind": kind, "line": tokens["line"], "col": tokens["col"]}
    if kind == "def":
        out |= {"name": tokens["name"], "params": list(tokens["params"]), "body": _statements(tokens["body"])}
    elif kind == "assign":
        scope = tokens.get("scope")
        out |= {"scope": scope if isinstance(scope, str) else None, "target": tokens["target"], "value": _plain(tokens["value"][0]), "comment": _comment(tokens)}
    elif kind == "call":
        out |= {"call": _plain(tokens["call"]), "comment": _comment(tokens)}
    elif kind == "while":
        out |= {"condition": _plain(tokens["condition"][0]), "body": _statements(tokens["body"])}
    elif kind == "if":
        out |= {
            "branches": [[_plain(b["condition"][0]), _statements(b["body"])] for b in tokens["branches"]],
            "else": _statements(tokens["else"]) if "else" in tokens else None,
        }
    elif kind == "halt":
        pass
    elif kind == "return":
        out |= {"value": _plain(tokens["value"][0]) if "value" in tokens else None}
    else:
        out |= {"text": tokens["text"]}
    return out


def _statements(tokens: pp.ParseResults) -> list[dict]:
    return [_statement(t) for t in tokens]


def parse(text: str) -> list[dict]:
    """The statements of a URScript file (see the module docstring for their form)."""
    if not text.endswith("\n"):
        text += "\n"
    result = FILE.parse_string(text, parse_all=True)
    statements = [_statement(t) for t in result if isinstance(t, pp.ParseResults) and "kind" in t]
    if "last" in result:
        statements.append({"kind": "call", "call": _plain(result["last"][0]), "comment": None, "line": text.count("\n"), "col": 1})
    return statements


def parse_expression(text: str):
    """One expression, e.g. the base pose in a header comment."""
    return _plain(EXPR.parse_string(text, parse_all=True)[0])
