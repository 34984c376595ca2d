"""Text syntax of wTLTL -> :class:`~pibb_tl.logic.Formula` (grammar: ``docs/grammar.md``).

Precedence, loosest first: ``=>`` (right assoc.), ``|``, ``&``, ``U T R D``
(right assoc.), prefix ``! F G``. A weight ``@w`` follows one operand of
``&``/``|`` and binds tighter than both: ``F A @2 | F B @1``. A time window
``[a,b]`` (seconds) follows a temporal operator: ``F[0,3] A``, ``A U[1,2] B``.
Every error is a :class:`FormulaSyntaxError` naming line and column with a
caret under the fault.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Collection

from pibb_tl.errors import PibbTlError
from pibb_tl.logic._formula import (
    ERR_BOUND_NEGATIVE, ERR_BOUND_NUMBER, ERR_BOUND_ORDER, is_valid_name, name_error,
)
from pibb_tl.logic._formula import MAX_WEIGHT, MIN_WEIGHT, Formula, Interval
from pibb_tl.logic.syntax import (
    And, Always, Atom, Bottom, Compare, Coord, Dist, Eventually, Implies, Not, Or, Release, Then, ThenDual,
    Top, Until,
)

__all__ = ["parse", "FormulaSyntaxError", "MAX_DEPTH"]

#: deepest nesting accepted (parentheses, prefix operators, chained U/=>); keeps
#: every later recursion (str, nnf, evaluation) far from Python's limit.
MAX_DEPTH = 64

ERR_EMPTY = "empty formula"
ERR_END = "unexpected end of formula"
ERR_UNEXPECTED = "unexpected {tok}"
ERR_UNKNOWN_OP = "unknown operator {tok}"
ERR_CHARACTER = "unexpected character {char!r}"
ERR_CLOSE = "missing ')' to close the '(' opened at column {col}"
ERR_WEIGHT = f"weight must be a positive number between {MIN_WEIGHT:g} and {MAX_WEIGHT:g}"
ERR_WEIGHT_PLACE = "a weight '@' is only allowed on an operand of '&' or '|'"
ERR_WEIGHT_MIXED = ("weights must be given on every operand of this '{op}' or on none "
                    "(to weight a whole group write e.g. '(A & B) @2')")
ERR_COMPARE = "expected a comparison <, <=, > or >= after {term}"
ERR_NUMBER = "expected a number after {op!r}"
ERR_FINITE = "number must be finite"
ERR_DIST = "expected dist(NAME), e.g. dist(A)"
ERR_NAME_CONTEXT = "name {name!r} is not a region of {context}"
ERR_NAME_KNOWN = "name {name!r} is not a known region"
ERR_NAME_LIST = " (known: {known})"
ERR_DEPTH = f"formula is nested too deeply (more than {MAX_DEPTH} levels)"
ERR_UTF8 = "formula is not valid UTF-8 text"
ERR_TYPE = "parse() needs a str (or UTF-8 bytes); got {type}"
ERR_BOUND = "expected a time bound (seconds) in the window [a,b]"
ERR_BOUND_COMMA = "expected ',' between the two bounds of the window [a,b]"
ERR_BOUND_CLOSE = "expected ']' to close the window [a,b] opened at column {col}"
ERR_NAMES = "{where}: {message}"

# Spellings from other logics, with the hint for ours.
_FOREIGN = {
    "&&": " (conjunction is '&' or 'and')",
    "||": " (disjunction is '|' or 'or')",
    "->": " (implication is '=>')",
    "<->": " (equivalence is not supported; write (a => b) & (b => a))",
    "<=>": " (equivalence is not supported; write (a => b) & (b => a))",
    "==": " (comparisons are <, <=, >, >=)",
    "!=": " (comparisons are <, <=, >, >=)",
    "=": " (comparisons are <, <=, >, >=; implication is '=>')",
    "~": " (negation is '!' or 'not')",
    "^": "", "-": "", "+": "", "*": "", "/": "", "%": "", "?": "", ":": "", ";": "",
}


class FormulaSyntaxError(PibbTlError):
    """A formula text that does not parse.

    ``str(err)`` is ``"<message> at line L, column C:"`` followed by the
    offending line and a caret under the fault.

    Attributes
    ----------
    message : str
        The short message, e.g. ``"unexpected ')'"``.
    text : str
        The whole formula text.
    position : int
        0-based character offset of the fault.
    line, column : int
        1-based line and column of the fault.
    """

    def __init__(self, message: str, text: str, position: int) -> None:
        self.message = message
        self.text = text
        self.position = max(0, min(position, len(text)))
        before = text[: self.position]
        self.line = before.count("\n") + 1
        self.column = self.position - (before.rfind("\n") + 1) + 1
        shown = text.split("\n")[self.line - 1]
        # Non-printing characters would shift the caret; show them as spaces.
        shown = "".join(c if c.isprintable() else " " for c in shown)
        super().__init__(
            f"{message} at line {self.line}, column {self.column}:\n  {shown}\n  {' ' * (self.column - 1)}^"
        )


@dataclass(frozen=True)
class _Tok:
    kind: str  # sym, name, num, true, false, coord, dist, bad, end
    text: str
    pos: int
    value: float = 0.0


_WORDS = {"true": ("true", "true"), "false": ("false", "false"), "not": ("sym", "!"),
          "and": ("sym", "&"), "or": ("sym", "|"), "dist": ("dist", "dist"),
          "x": ("coord", "x"), "y": ("coord", "y"), "z": ("coord", "z")}
_TOKEN_RE = re.compile(
    r"(?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<bad><->|<=>|&&|\|\||->|==|!=)"
    r"|(?P<sym>=>|<=|>=|[()!&|@<>,\[\]])"
    r"|(?P<bad1>[=~^+\-*/%?:;])"
)


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos, n = 0, len(text)
    while pos < n:
        c = text[pos]
        if c.isspace():
            pos += 1
            continue
        m = _TOKEN_RE.match(text, pos)
        if m is None:
            raise FormulaSyntaxError(ERR_CHARACTER.format(char=c), text, pos)
        kind, word = m.lastgroup, m.group()
        if kind == "num":
            # A sign belongs to a number only where a number may stand (after a comparison, '@',
            # or in a window, where the bound check then says what is wrong with a negative one).
            if word[0] in "+-" and not (toks and toks[-1].text in ("<", "<=", ">", ">=", "@", "[", ",")):
                kind, word = "bad", word[0]
                toks.append(_Tok(kind, word, pos))
                pos += 1
                continue
            toks.append(_Tok("num", word, pos, float(word)))
        elif kind == "name":
            k, t = _WORDS.get(word, ("name", word))
            toks.append(_Tok(k, t if k == "sym" else word, pos))
        elif kind in ("bad", "bad1"):
            toks.append(_Tok("bad", word, pos))
        else:
            toks.append(_Tok("sym", word, pos))
        pos = m.end()
    toks.append(_Tok("end", "", n))
    return toks


def _describe(tok: _Tok) -> str:
    if tok.kind == "num":
        return f"number {tok.text}"
    if tok.kind == "name":
        return f"name {tok.text!r}"
    return repr(tok.text)


# Tokens that can begin an operand; decides whether F/G are operators or region names.
_STARTS = frozenset({"(", "!"})


def _can_start(tok: _Tok) -> bool:
    if tok.kind == "sym":
        return tok.text in _STARTS
    if tok.kind == "name":
        return tok.text not in ("U", "T", "R", "D")
    return tok.kind in ("true", "false", "coord", "dist")


_BINARY = {"U": Until, "T": Then, "R": Release, "D": ThenDual}


class _Parser:
    def __init__(self, text: str, names: Collection[str] | None, context: str | None) -> None:
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.depth = 0
        self.names = None if names is None else frozenset(names)
        self.context = context
        for name in sorted(self.names or (), key=str):
            if not is_valid_name(name):
                where = f"region name of {context}" if context else "region name"
                raise PibbTlError(ERR_NAMES.format(where=where, message=name_error(name)))

    # -- helpers -------------------------------------------------------------------
    def peek(self, ahead: int = 0) -> _Tok:
        return self.toks[min(self.i + ahead, len(self.toks) - 1)]

    def advance(self) -> _Tok:
        tok = self.toks[self.i]
        self.i = min(self.i + 1, len(self.toks) - 1)
        return tok

    def fail(self, message: str, tok: _Tok) -> FormulaSyntaxError:
        return FormulaSyntaxError(message, self.text, tok.pos)

    def unexpected(self, tok: _Tok) -> FormulaSyntaxError:
        if tok.kind == "end":
            return self.fail(ERR_EMPTY if tok.pos == 0 or not self.text.strip() else ERR_END, tok)
        if tok.kind == "bad":
            return self.fail(ERR_UNKNOWN_OP.format(tok=repr(tok.text)) + _FOREIGN.get(tok.text, ""), tok)
        return self.fail(ERR_UNEXPECTED.format(tok=_describe(tok)), tok)

    def after_operand(self, tok: _Tok) -> FormulaSyntaxError:
        # A word where an operator belongs is most likely an operator we lack ("A until B").
        if tok.kind in ("name", "coord", "true", "false", "dist"):
            return self.fail(ERR_UNKNOWN_OP.format(tok=repr(tok.text)), tok)
        return self.unexpected(tok)

    def is_sym(self, text: str) -> bool:
        tok = self.peek()
        return tok.kind == "sym" and tok.text == text

    def enter(self, tok: _Tok) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.fail(ERR_DEPTH, tok)

    # -- grammar ---------------------------------------------------------------------
    def formula(self) -> Formula:
        f = self.implication()
        tok = self.peek()
        if tok.kind != "end":
            raise self.after_operand(tok)
        return f

    def implication(self) -> Formula:
        # Right associative, iterative so long chains cost no Python stack.
        parts = [self.weightless(self.disjunction())]
        start = self.depth
        while self.is_sym("=>"):
            self.enter(self.advance())
            parts.append(self.weightless(self.disjunction()))
        self.depth = start
        f = parts[-1]
        for left in reversed(parts[:-1]):
            f = Implies(left, f)
        return f

    def weightless(self, item: tuple[Formula, float | None, _Tok | None]) -> Formula:
        f, w, at = item
        if w is not None:
            raise self.fail(ERR_WEIGHT_PLACE, at)
        return f

    def disjunction(self) -> tuple[Formula, float | None, _Tok | None]:
        return self.nary("|", self.conjunction, Or)

    def conjunction(self) -> tuple[Formula, float | None, _Tok | None]:
        return self.nary("&", self.weighted, And)

    def nary(self, symbol: str, operand, cls) -> tuple[Formula, float | None, _Tok | None]:
        items = [operand()]
        while self.is_sym(symbol):
            self.advance()
            items.append(operand())
        if len(items) == 1:
            return items[0]  # a lone weight travels up to the enclosing '|'
        weighted = [w is not None for _, w, _ in items]
        if any(weighted) and not all(weighted):
            at = next(tok for (_, w, tok) in items if w is not None)
            raise self.fail(ERR_WEIGHT_MIXED.format(op=symbol), at)
        weights = tuple(w for _, w, _ in items) if all(weighted) else None
        return cls(tuple(f for f, _, _ in items), weights), None, None

    def weighted(self) -> tuple[Formula, float | None, _Tok | None]:
        f = self.temporal()
        if not self.is_sym("@"):
            return f, None, None
        at = self.advance()
        tok = self.advance()
        if tok.kind != "num" or not (MIN_WEIGHT <= tok.value <= MAX_WEIGHT):
            raise self.fail(ERR_WEIGHT, tok if tok.kind == "num" else at)
        return f, tok.value, at

    def temporal(self) -> Formula:
        # a U b T c == a U (b T c): right associative, built iteratively.
        parts = [self.unary()]
        ops: list[tuple[type, Interval | None]] = []
        start = self.depth
        while self.peek().kind == "name" and self.peek().text in _BINARY:
            self.enter(self.peek())
            cls = _BINARY[self.advance().text]
            ops.append((cls, self.window()))
            parts.append(self.unary())
        self.depth = start
        f = parts[-1]
        for left, (cls, window) in zip(reversed(parts[:-1]), reversed(ops)):
            f = cls(left, f, window)
        return f

    def window(self) -> Interval | None:
        """An optional ``[a,b]`` after a temporal operator (seconds, ``0 <= a <= b``)."""
        if not self.is_sym("["):
            return None
        opened = self.advance()
        lo = self.bound()
        if not self.is_sym(","):
            raise self.fail(ERR_BOUND_COMMA, self.peek())
        self.advance()
        hi = self.bound()
        if not self.is_sym("]"):
            col = FormulaSyntaxError("", self.text, opened.pos).column
            raise self.fail(ERR_BOUND_CLOSE.format(col=col), self.peek())
        self.advance()
        if lo.value > hi.value:
            raise self.fail(ERR_BOUND_ORDER, lo)
        return Interval(lo.value, hi.value)

    def bound(self) -> _Tok:
        tok = self.advance()
        if tok.kind != "num":
            raise self.fail(ERR_BOUND, tok)
        if not math.isfinite(tok.value):
            raise self.fail(ERR_BOUND_NUMBER, tok)
        if tok.value < 0:
            raise self.fail(ERR_BOUND_NEGATIVE, tok)
        return tok

    def unary(self) -> Formula:
        # Prefix chains (!!F G a) are collected in a loop, then applied inside out.
        prefixes: list[tuple[type, Interval | None]] = []
        start = self.depth
        while True:
            tok = self.peek()
            if tok.kind == "sym" and tok.text == "!":
                self.enter(tok)
                self.advance()
                prefixes.append((Not, None))
                continue
            after = self.peek(1)
            windowed = after.kind == "sym" and after.text == "["
            if not (tok.kind == "name" and tok.text in ("F", "G") and (windowed or _can_start(after))):
                break
            self.enter(tok)
            self.advance()
            prefixes.append((Eventually if tok.text == "F" else Always, self.window()))
        f = self.primary()
        self.depth = start
        for cls, window in reversed(prefixes):
            f = cls(f) if cls is Not else cls(f, window)
        return f

    def primary(self) -> Formula:
        tok = self.advance()
        if tok.kind == "sym" and tok.text == "(":
            self.enter(tok)
            f = self.implication()
            self.depth -= 1
            close = self.peek()
            if not self.is_sym(")"):
                if close.kind == "end":
                    col = FormulaSyntaxError("", self.text, tok.pos).column
                    raise self.fail(ERR_CLOSE.format(col=col), close)
                raise self.after_operand(close)
            self.advance()
            return f
        if tok.kind == "true":
            return Top()
        if tok.kind == "false":
            return Bottom()
        if tok.kind == "coord":
            return self.comparison(Coord("xyz".index(tok.text)), tok.text)
        if tok.kind == "dist":
            if not self.is_sym("("):
                raise self.fail(ERR_DIST, self.peek())
            self.advance()
            name = self.advance()
            if name.kind != "name":
                raise self.fail(ERR_DIST, name)
            self.check_name(name)
            if not self.is_sym(")"):
                raise self.fail(ERR_DIST, self.peek())
            self.advance()
            return self.comparison(Dist(name.text), f"dist({name.text})")
        if tok.kind == "name":
            self.check_name(tok)
            return Atom(tok.text)
        raise self.unexpected(tok)

    def comparison(self, term: Coord | Dist, shown: str) -> Formula:
        op = self.peek()
        if not (op.kind == "sym" and op.text in ("<", "<=", ">", ">=")):
            raise self.fail(ERR_COMPARE.format(term=shown), op)
        self.advance()
        num = self.advance()
        if num.kind != "num":
            raise self.fail(ERR_NUMBER.format(op=op.text), num)
        if not math.isfinite(num.value):
            raise self.fail(ERR_FINITE, num)
        return Compare(term, op.text, num.value)

    def check_name(self, tok: _Tok) -> None:
        if self.names is None or tok.text in self.names:
            return
        if self.context:
            message = ERR_NAME_CONTEXT.format(name=tok.text, context=self.context)
        else:
            message = ERR_NAME_KNOWN.format(name=tok.text)
        if self.names:
            message += ERR_NAME_LIST.format(known=", ".join(sorted(self.names)))
        raise self.fail(message, tok)


def parse(text: str | bytes, *, names: Collection[str] | None = None, context: str | None = None) -> Formula:
    """Parse wTLTL text into an immutable :class:`Formula`.

    Parameters
    ----------
    text : str or bytes
        The formula, e.g. ``"(F A @2 | F B @1) & F G & (!G U (A | B)) & G !O"``.
        Bytes are decoded as UTF-8.
    names : collection of str, optional
        Region names the formula may use; any other name is an error. Each must
        be a valid region name (ASCII letters, digits, ``_``; not a reserved
        word such as ``true``, ``dist`` or ``x``): one that is not raises
        :class:`~pibb_tl.errors.PibbTlError` before the text is read.
    context : str, optional
        Where the names come from, for the error, e.g. ``"task case2"``.

    Returns
    -------
    Formula

    Raises
    ------
    FormulaSyntaxError
        On any malformed text (a ``PibbTlError``, hence a ``ValueError``);
        ``str()`` shows line, column and a caret.
    PibbTlError
        If ``names`` holds a name that cannot name a region.
    TypeError
        If ``text`` is neither str nor bytes.
    """
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            shown = bytes(text).decode("utf-8", errors="replace")
            raise FormulaSyntaxError(ERR_UTF8, shown, len(bytes(text)[: exc.start].decode("utf-8"))) from None
    if not isinstance(text, str):
        raise TypeError(ERR_TYPE.format(type=type(text).__name__))
    return _Parser(text, names, context).formula()
