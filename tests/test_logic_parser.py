"""The wTLTL text grammar: precedence, printing, errors, round trip, fuzzing."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings, strategies as st

from logic_oracle import formulas
from pibb_tl.logic.parser import FormulaSyntaxError, parse
from pibb_tl.logic.parser import MAX_DEPTH
from pibb_tl.logic.syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Dist, Eventually, Implies, Not, Or, Release, Then, ThenDual,
    Top, Until,
)

A, B, C, G, O = (Atom(n) for n in "ABCGO")
SETTINGS = settings(max_examples=200, deadline=None)


# ----------------------------------------------------------------------------- precedence
@pytest.mark.parametrize(
    "text, tree",
    [
        ("true", Top()),
        ("false", Bottom()),
        ("A", A),
        ("a & b & c", And((Atom("a"), Atom("b"), Atom("c")))),
        ("(A & B) & C", And((And((A, B)), C))),
        ("A | B & C", Or((A, And((B, C))))),
        ("A & B | C", Or((And((A, B)), C))),
        ("A and B or not C", Or((And((A, B)), Not(C)))),
        ("!A U B", Until(Not(A), B)),
        ("F A U B", Until(Eventually(A), B)),
        ("A U B & C", And((Until(A, B), C))),
        ("A U B U C", Until(A, Until(B, C))),
        ("A T B U C", Then(A, Until(B, C))),
        ("A R B", Release(A, B)),
        ("A D B", ThenDual(A, B)),
        ("A => B => C", Implies(A, Implies(B, C))),
        ("A | B => C & A", Implies(Or((A, B)), And((C, A)))),
        ("!!F G A", Not(Not(Eventually(Always(A))))),
        ("G !O", Always(Not(O))),
        ("x < 0.3", Compare(Coord(0), "<", 0.3)),
        ("y >= 1", Compare(Coord(1), ">=", 1.0)),
        ("z > -1e-2", Compare(Coord(2), ">", -0.01)),
        ("dist(A) < 0.05", Compare(Dist("A"), "<", 0.05)),
        ("G (x > 0) & F (y < 1)", And((Always(Compare(Coord(0), ">", 0)), Eventually(Compare(Coord(1), "<", 1))))),
        ("F A @2 | F B @1", Or((Eventually(A), Eventually(B)), (2.0, 1.0))),
        ("A @0.5 & B @1.5 & C @1", And((A, B, C), (0.5, 1.5, 1.0))),
        ("(A & B) @2 | C @1", Or((And((A, B)), C), (2.0, 1.0))),
        ("A U B @3 & C @1", And((Until(A, B), C), (3.0, 1.0))),
        # G and F are also region names where no operand follows (case 2 has a region G)
        ("F G", Eventually(G)),
        ("G", G),
        ("G G", Always(G)),
        ("!G U (A | B)", Until(Not(G), Or((A, B)))),
        ("F G & A", And((Eventually(G), A))),
        ("T U A", Until(Atom("T"), A)),
        ("F (U)", Eventually(Atom("U"))),
        ("F\n  A\t&\r\nB", And((Eventually(A), B))),
    ],
)
def test_parse(text, tree):
    assert parse(text) == tree
    assert parse(str(tree)) == tree


def test_paper_formulas():
    case1 = parse("(A T B) & (!B U A) & G (!O1 & !O2)")
    assert case1 == And((Then(A, B), Until(Not(B), A), Always(And((Not(Atom("O1")), Not(Atom("O2")))))))
    assert str(case1) == "(A T B) & (!B U A) & G (!O1 & !O2)"
    text = "(F A @1 | F B @2) & F G & (!G U (A | B)) & G !O"
    case2 = parse(text)
    assert str(case2) == text
    assert case2.args[0] == Or((Eventually(A), Eventually(B)), (1.0, 2.0))
    assert case2.names == frozenset("ABGO")
    assert str(parse("!(x > 0.5) U (y > 0.5)")) == "!(x > 0.5) U (y > 0.5)"


def test_bytes_and_names():
    assert parse(b"F A", names={"A"}) == Eventually(A)
    with pytest.raises(TypeError):
        parse(3)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "text, message, column",
    [
        ("A & )", "unexpected ')'", 5),
        ("A)", "unexpected ')'", 2),
        ("A ^ B", "unknown operator '^'", 3),
        ("A && B", "unknown operator '&&'", 3),
        ("A -> B", "unknown operator '->'", 3),
        ("A until B", "unknown operator 'until'", 3),
        ("~A", "unknown operator '~'", 1),
        ("F A @0 | F B @1", "weight must be a positive number", 6),
        ("F A @-1 | F B @1", "weight must be a positive number", 6),
        ("F A @x | F B @1", "weight must be a positive number", 5),
        ("F A @1e999 | F B @1", "weight must be a positive number", 6),
        ("F A @2 | F B", "weights must be given on every operand", 5),
        ("F (A @2)", "only allowed on an operand of '&' or '|'", 6),
        ("", "empty formula", 1),
        ("   ", "empty formula", 4),
        ("A &", "unexpected end of formula", 4),
        ("(A | B", "missing ')' to close the '(' opened at column 1", 7),
        ("x > ", "expected a number after '>'", 5),
        ("x A", "expected a comparison", 3),
        ("x > 1e999", "number must be finite", 5),
        ("dist A < 1", "expected dist(NAME)", 6),
        ("A $ B", "unexpected character '$'", 3),
        ("A < 1", "unexpected '<'", 3),
        ("0.5", "unexpected number 0.5", 1),
    ],
)
def test_errors(text, message, column):
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text)
    err = info.value
    assert isinstance(err, ValueError)
    assert message in err.message
    assert (err.line, err.column) == (1, column)
    lines = str(err).split("\n")
    assert lines[0].endswith(f"at line 1, column {column}:")
    assert lines[1] == "  " + text.replace("\n", " ")
    assert lines[2] == "  " + " " * (column - 1) + "^"


def test_error_shows_line_and_caret():
    with pytest.raises(FormulaSyntaxError) as info:
        parse("F A\n  & G (B |)")
    err = info.value
    assert (err.line, err.column) == (2, 11)
    assert str(err) == "unexpected ')' at line 2, column 11:\n    & G (B |)\n            ^"


def test_unknown_region_names():
    with pytest.raises(FormulaSyntaxError) as info:
        parse("F A & F C", names={"A", "B", "G", "O"}, context="task case2")
    assert info.value.message.startswith("name 'C' is not a region of task case2")
    assert info.value.column == 9
    with pytest.raises(FormulaSyntaxError, match="name 'C' is not a known region"):
        parse("dist(C) < 1", names=set())


@pytest.mark.parametrize("text", ["(" * 200 + "A" + ")" * 200, "!" * 500 + "A", "A U " * 300 + "A",
                                  "A => " * 300 + "A", "F " * 400 + "A"])
def test_deep_nesting_is_a_syntax_error(text):
    with pytest.raises(FormulaSyntaxError, match="nested too deeply"):
        parse(text)


def test_depth_limit_is_generous():
    parse("(" * (MAX_DEPTH - 1) + "A" + ")" * (MAX_DEPTH - 1))


def test_constructors_validate():
    for bad in [lambda: Atom("x"), lambda: Atom("1a"), lambda: And((A,)), lambda: And((A, B), (1.0,)),
                lambda: Or((A, B), (1.0, 0.0)), lambda: Compare(Coord(0), "==", 1), lambda: Coord(3),
                lambda: Compare(Coord(0), "<", float("nan")), lambda: Not("A")]:
        with pytest.raises(ValueError):
            bad()


# ----------------------------------------------------------------------------- round trip
@SETTINGS
@given(formulas(names=("A", "B", "G", "F", "U", "T", "R", "D", "O_1"), max_leaves=10))
def test_str_parse_round_trip(f):
    assert parse(str(f)) == f
    assert parse(str(f.nnf())) == f.nnf()


# ----------------------------------------------------------------------------- fuzzing
def _only_syntax_errors(text):
    try:
        parse(text)
    except FormulaSyntaxError as err:
        str(err)  # the message renders
        assert 1 <= err.line and 1 <= err.column


@SETTINGS
@given(st.text(max_size=60))
def test_fuzz_text(text):
    _only_syntax_errors(text)


@SETTINGS
@given(st.binary(max_size=60))
def test_fuzz_bytes(data):
    _only_syntax_errors(data)


ALPHABET = list("()!&|@<>=-+.~^ \n\tFGUTRDxyzABC0123456789e,[]") + ["=>", "dist(", "true", "not ", " and ", "@2",
                                                                       "[0,1]", "F[", "U[2,"]


@SETTINGS
@given(formulas(max_leaves=8), st.integers(0, 2**32 - 1))
def test_fuzz_mutated_formulas(f, seed):
    rng = random.Random(seed)
    text = list(str(f))
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(text) + 1)
        op = rng.random()
        if op < 0.4 and text:
            del text[min(i, len(text) - 1)]
        elif op < 0.7:
            text.insert(i, rng.choice(ALPHABET))
        elif text:
            text[min(i, len(text) - 1)] = rng.choice(ALPHABET)
    _only_syntax_errors("".join(text))


@SETTINGS
@given(st.lists(st.sampled_from(ALPHABET), max_size=25))
def test_fuzz_grammar_soup(pieces):
    _only_syntax_errors("".join(pieces))


# ----------------------------------------------------------------------------- bounded weights (issue 13)
@pytest.mark.parametrize("text, column", [("F A @1e308 | F B @1", 6), ("F A @1 | F B @1e-7", 15),
                                          ("F A @2e6 & F B @1", 6)])
def test_weights_outside_the_bound_are_syntax_errors(text, column):
    # @1e308 used to parse and make every robustness 0 (w / sum w overflowed to 0)
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text)
    assert "weight must be a positive number between 1e-06 and 1e+06" in info.value.message
    assert info.value.column == column  # the caret points at the weight itself


def test_weight_bound_in_constructors_and_extremes_keep_the_sign():
    import numpy as np

    from pibb_tl.errors import PibbTlError

    for bad in (1e308, 1e-7, float("inf"), float("nan"), 0.0, -1.0, True):
        with pytest.raises(PibbTlError, match="between 1e-06 and 1e\\+06"):
            Or((A, B), (bad, 1.0))
    # the extreme accepted ratio still gives the sign of the unweighted formula, never 0
    f = parse("F (x > 0.5) @1e6 | F (y > 0.5) @1e-6")
    Y = np.array([[[0.7, 0.1], [0.8, 0.2]], [[0.1, 0.1], [0.2, 0.3]]])
    r, plain = f.robustness(Y), parse("F (x > 0.5) | F (y > 0.5)").robustness(Y)
    assert np.all(r != 0) and np.array_equal(np.sign(r), np.sign(plain))


# ----------------------------------------------------------------------------- region names (issue 13)
@pytest.mark.parametrize("name", ["true", "false", "dist", "x", "y", "z", "and", "or", "not", "é", "Aé", "ｘ", "1A", ""])
def test_names_that_cannot_name_a_region_are_refused(name):
    from pibb_tl.errors import PibbTlError

    # the task loader passes its region names here: a reserved or non-ASCII name used to be accepted
    with pytest.raises(PibbTlError, match="is not a valid region name") as info:
        parse("F A", names=["A", name], context="task t")
    assert not isinstance(info.value, FormulaSyntaxError)  # the names are at fault, not the text
    assert "region name of task t" in str(info.value)


def test_operator_letters_still_name_regions():
    assert parse("F G & !F U (D)", names=["G", "F", "D"]) == And((Eventually(G), Until(Not(Atom("F")), Atom("D"))))


# ----------------------------------------------------------------------------- walk and replace (issue 11)
def test_walk_is_pre_order():
    f = parse("F A & !(B U[0,1] C)")
    assert [str(g) for g in f.walk()] == ["F A & !(B U[0,1] C)", "F A", "A", "!(B U[0,1] C)", "B U[0,1] C",
                                         "B", "C"]
    assert f.names == {"A", "B", "C"} and parse("G (x > 0) & F (dist(O) < 1)").names == {"O"}
    assert parse("G (x > 0) & F (z < 1)").axes == {0, 2}


def test_replace_rewrites_top_down_and_keeps_the_rest():
    f = parse("(F A @1 | F[0,2] B @2) & G !A & (A T[1,2] B)")
    g = f.replace(lambda h: Atom("C") if h == A else None)
    assert g == parse("(F C @1 | F[0,2] B @2) & G !C & (C T[1,2] B)")  # weights and windows kept
    assert f.replace(lambda h: None) is f  # nothing changed: the same object
    # a replacement is not rewritten again
    assert A.replace(lambda h: Not(A) if h == A else None) == Not(A)
    # strip every window
    untimed = f.replace(lambda h: type(h)(*h.children) if getattr(h, "interval", None) else None)
    assert untimed == parse("(F A @1 | F B @2) & G !A & (A T B)")
    with pytest.raises(TypeError, match="must return a Formula or None"):
        f.replace(lambda h: "A")


def test_logic_modules_form_no_import_cycle():
    import ast
    from pathlib import Path

    import pibb_tl.logic as logic

    folder = Path(logic.__file__).parent
    imports = {}
    for path in folder.glob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                names.add(node.module or "")
        imports[path.stem] = names
    # the tree never imports the evaluator (which imports the tree), lazily or not
    for tree_module in ("syntax", "_formula", "parser", "routes"):
        assert not imports[tree_module] & {"robustness", "_compiler", "_exact", "_smooth", "_windows"}
    # one rho_max constant
    texts = "".join(p.read_text() for p in folder.glob("*.py"))
    assert texts.count("= 1e3") == 1 and "rho_max: float = 1e3" not in texts
