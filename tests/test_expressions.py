"""The safe expression language: what it computes and what it refuses."""

from __future__ import annotations

import math

import pytest

from corpet_cosim.scenario.expressions import MAX_DEPTH, MAX_LENGTH, ExpressionError, parse


@pytest.mark.parametrize(
    ("text", "x", "expected"),
    [
        ("x + 0.1*sin(x)", 0.7, 0.7 + 0.1 * math.sin(0.7)),
        (
            "0.1*sin(x)*x + cos(x)**2*log(1 + x**2)",
            -1.3,
            0.1 * math.sin(-1.3) * -1.3 + math.cos(-1.3) ** 2 * math.log(1 + 1.69),
        ),
        ("-x % 3 + abs(x) + max(x, 2) + min(x, 2)", 1.5, (-1.5 % 3) + 1.5 + 2 + 1.5),
        (
            "sqrt(exp(x)) + tanh(x) + atan2(x, 1) + pi + e",
            0.2,
            math.sqrt(math.exp(0.2)) + math.tanh(0.2) + math.atan2(0.2, 1) + math.pi + math.e,
        ),
        ("sign(x) * sat(3*x)", -0.5, -1.0 * -1.0),
    ],
)
def test_computes(text, x, expected):
    assert parse(text, ("x",))(x) == pytest.approx(expected, rel=1e-15)


def test_vector_variables():
    f = parse("x2 + 0.5*x1**2/(1 + x1**2)", ("x1", "x2"))
    assert f(2.0, 3.0) == pytest.approx(3.0 + 0.5 * 4 / 5)
    assert f.used == {"x1", "x2"}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x.real", "attribute access"),
        ("__import__('os').system('true')", "only calls of whitelisted functions by name"),
        ("__class__", "may not start with '_'"),
        ("(lambda: 1)()", "only calls of whitelisted functions"),
        ("lambda y: y", "lambdas"),
        ("[y for y in range(3)]", "comprehensions"),
        ("sum(y for y in (1, 2))", "not allowed"),
        ("eval('1')", "function 'eval' is not allowed"),
        ("open('/etc/passwd')", "function 'open' is not allowed"),
        ("x[0]", "subscripts"),
        ("'abc'", "only numbers"),
        ("sin(x=1)", "keyword arguments"),
        ("sin(1, 2)", "takes 1 argument"),
        ("y + 1", "unknown name 'y'"),
        ("x if x > 0 else 0", "conditional expressions"),
        ("x > 0", "comparisons"),
        ("x +", "syntax error"),
        ("", "empty"),
        ("import os", "syntax error"),
        ("sin", "is a function"),
        ("1e400", "finite"),
    ],
)
def test_rejects(text, message):
    with pytest.raises(ExpressionError, match=message):
        parse(text, ("x",))


def test_rejects_over_long_input():
    with pytest.raises(ExpressionError, match="characters long"):
        parse("x+" * (MAX_LENGTH // 2) + "x", ("x",))


def test_rejects_deep_nesting():
    with pytest.raises(ExpressionError, match="nested deeper"):
        parse("(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), ("x",))
    with pytest.raises(ExpressionError, match="nested deeper"):
        parse("-" * (MAX_DEPTH + 5) + "x", ("x",))


def test_suggests_close_names():
    with pytest.raises(ExpressionError, match="did you mean 'sin'"):
        parse("sni(x)", ("x",))
