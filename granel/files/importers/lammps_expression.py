"""The value of a LAMMPS ``equal``-style expression made of numbers, as LAMMPS evaluates it.

LAMMPS's rules (checked against the wheel's ``lmp``: ``-2^2`` is 4, ``2^3^2`` is 64, ``10/4/5`` is 0.5):
unary minus and ``!`` bind tightest, then ``^`` (left to right), then ``* / %``, then ``+ -``. Besides
numbers, the expression may name ``PI`` and ``v_NAME`` (looked up in the variables given) and call the
one-argument math functions below. Anything else (comparisons, per-atom or thermo keywords, ``time``,
``step``) makes the value unknown (None): the caller says what it could not evaluate.

The parser is a shunting-yard loop without recursion, so an expression of any length costs time linear
in its length and never hits Python's recursion limit.
"""

from __future__ import annotations

import math
import re

__all__ = ["evaluate", "MAX_EXPRESSION"]

#: characters: a longer expression is not evaluated (LAMMPS's own lines are far shorter)
MAX_EXPRESSION = 1_000_000

_TOKEN = re.compile(r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op>[-+*/^%(),!]))")
_FUNCTIONS = {"sqrt": math.sqrt, "exp": math.exp, "ln": math.log, "log": math.log10, "abs": abs,
              "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
              "atan": math.atan, "ceil": math.ceil, "floor": math.floor, "round": round}
_BINARY = {"+": (1, lambda a, b: a + b), "-": (1, lambda a, b: a - b), "*": (2, lambda a, b: a * b),
           "/": (2, lambda a, b: a / b), "%": (2, lambda a, b: math.fmod(a, b)), "^": (3, lambda a, b: a ** b)}
_UNARY = 4


class _Unknown(Exception):
    pass


def _tokens(text: str, variables: dict[str, str]):
    pos, n = 0, len(text)
    while pos < n:
        m = _TOKEN.match(text, pos)
        if m is None:
            if text[pos:].strip() == "":
                return
            raise _Unknown
        pos = m.end()
        if m.group("num") is not None:
            yield "num", float(m.group("num"))
        elif m.group("name") is not None:
            name = m.group("name")
            if name == "PI":
                yield "num", math.pi
            elif name.startswith("v_") and _is_number(variables.get(name[2:], "")):
                yield "num", float(variables[name[2:]])
            elif name in _FUNCTIONS:
                yield "fn", name
            else:
                raise _Unknown
        else:
            yield "op", m.group("op")


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def evaluate(text: str, variables: dict[str, str] | None = None) -> float | None:
    """The value of the expression ``text`` (LAMMPS's precedence), None where it holds anything but
    numbers, ``PI``, ``v_NAME`` of ``variables`` that are themselves numbers, the operators and the math
    functions, or where it cannot be evaluated (division by zero, overflow)."""
    text = text.strip().strip("\"'")
    if not text or len(text) > MAX_EXPRESSION:
        return None
    values: list[float] = []
    ops: list[tuple[str, str]] = []  # ("bin", op) / ("neg"|"pos"|"not", _) / ("(", fn or "")

    def apply(op):
        kind, what = op
        if kind == "bin":
            if len(values) < 2:
                raise _Unknown
            b, a = values.pop(), values.pop()
            values.append(_BINARY[what][1](a, b))
        else:
            if not values:
                raise _Unknown
            a = values.pop()
            values.append(-a if kind == "neg" else a if kind == "pos" else float(a == 0.0))

    try:
        expect_value = True
        for kind, tok in _tokens(text, variables or {}):
            if kind == "num":
                if not expect_value:
                    raise _Unknown
                values.append(tok)
                expect_value = False
            elif kind == "fn":
                ops.append(("fn", tok))
                expect_value = True
            elif tok == "(":
                if not expect_value:
                    raise _Unknown
                fn = ops.pop()[1] if ops and ops[-1][0] == "fn" else ""
                ops.append(("(", fn))
            elif tok == ")":
                while ops and ops[-1][0] != "(":
                    apply(ops.pop())
                if not ops or expect_value:
                    raise _Unknown
                fn = ops.pop()[1]
                if fn:
                    values.append(float(_FUNCTIONS[fn](values.pop())))
                expect_value = False
            elif tok == ",":
                raise _Unknown
            elif expect_value:  # a unary operator
                if tok not in "-+!":
                    raise _Unknown
                ops.append(({"-": "neg", "+": "pos", "!": "not"}[tok], tok))
            else:
                rank = _BINARY[tok][0]
                while ops and ops[-1][0] in ("bin", "neg", "pos", "not") and (
                        ops[-1][0] != "bin" or _BINARY[ops[-1][1]][0] >= rank):
                    apply(ops.pop())
                ops.append(("bin", tok))
                expect_value = True
        if expect_value:
            raise _Unknown
        while ops:
            op = ops.pop()
            if op[0] in ("(", "fn"):
                raise _Unknown
            apply(op)
        if len(values) != 1:
            raise _Unknown
        result = float(values[0])
    except (_Unknown, ZeroDivisionError, OverflowError, ValueError, TypeError):
        return None
    return result if math.isfinite(result) else None
