"""Selection expressions over run configurations (``--where EXPR``, ``read_runs(..., where=)``).

    law == "stacked_mono" and scenario.true.right.rotation_offset_deg[0] <= -0.5
    run.lambda in (0.5, 1.0) or not run.feature_noise == 0

A key is a configuration key as :func:`vslog.log.runs.configuration` names it (dotted, with
``[i]`` for a list element; Python keywords such as ``lambda`` are fine inside it). Allowed:
comparisons (``== != < <= > >= in not in``), ``and``, ``or``, ``not``, parentheses, numbers,
strings, ``true``/``false``/``True``/``False``/``None``, tuples and lists of those. Nothing is
called and nothing else is evaluated. A run that lacks a key holds None there; a comparison
that cannot be made (None < 0.5) does not select the run.
"""

from __future__ import annotations

import ast
import io
import keyword
import tokenize
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from vslog.errors import InvalidValue

_WORDS = {"and", "or", "not", "in", "is", "True", "False", "None"}
_CONSTANT_WORDS = {"true": "True", "false": "False", "null": "None"}
_NODES = (ast.Expression, ast.BoolOp, ast.And, ast.Or, ast.UnaryOp, ast.Not, ast.USub, ast.UAdd, ast.Compare,
          ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.In, ast.NotIn, ast.Is, ast.IsNot, ast.Constant,
          ast.Name, ast.Load, ast.Tuple, ast.List)


@dataclass(frozen=True)
class Where:
    """A parsed selection: ``keys`` it names, and ``__call__(configuration) -> bool``."""

    text: str
    keys: tuple[str, ...]
    _code: Any

    def __call__(self, config: Mapping[str, Any]) -> bool:
        env = {f"__k{i}": config.get(k) for i, k in enumerate(self.keys)}
        try:
            return bool(eval(self._code, {"__builtins__": {}}, env))  # only the nodes parse_where allows
        except TypeError:  # None < 0.5, "a" < 1: not selected
            return False

    def check_keys(self, known: Iterable[str]) -> None:
        """InvalidValue naming the first key that none of the runs has, with the known keys that
        end like it (``known`` in the order they are offered: the keys that differ first)."""
        known = list(known)
        for k in self.keys:
            if k not in known:
                near = [x for x in known if x.endswith("." + k)] or [
                    x for x in known if x.rsplit(".", 1)[-1] == k.rsplit(".", 1)[-1]]
                hint = ("did you mean " + " or ".join(map(repr, near[:3])) + "?" if near
                        else "known: " + ", ".join(_summary(known)))
                raise InvalidValue("where", f"{self.text!r}: unknown key {k!r} ({hint})")


def _summary(keys: list[str], n: int = 12) -> list[str]:
    return keys[:n] + ([f"... {len(keys) - n} more"] if len(keys) > n else [])


def parse_where(text: str) -> Where:
    """Parse a selection expression (module docstring); InvalidValue("where", ...) when it does not."""
    if not isinstance(text, str) or not text.strip():
        raise InvalidValue("where", f"{text!r}: an empty expression selects nothing")
    try:
        toks = list(tokenize.generate_tokens(io.StringIO(text.strip()).readline))
    except (tokenize.TokenError, IndentationError, SyntaxError) as exc:
        raise InvalidValue("where", f"{text!r} does not parse ({exc.args[0]})") from None
    keys: list[str] = []
    out: list[str] = []
    i = 0
    while i < len(toks):
        t = toks[i]
        if t.type == tokenize.NAME and t.string in _CONSTANT_WORDS:
            out.append(_CONSTANT_WORDS[t.string])
            i += 1
            continue
        if t.type == tokenize.NAME and t.string not in _WORDS:
            key = t.string
            i += 1
            while i + 1 < len(toks):  # .name or [index]
                if toks[i].string == "." and toks[i + 1].type == tokenize.NAME:
                    key += "." + toks[i + 1].string
                    i += 2
                elif (toks[i].string == "[" and i + 2 < len(toks) and toks[i + 1].type == tokenize.NUMBER
                      and toks[i + 2].string == "]"):
                    key += f"[{toks[i + 1].string}]"
                    i += 3
                else:
                    break
            if keyword.iskeyword(key):
                raise InvalidValue("where", f"{text!r} does not parse (unexpected {key!r})")
            if key not in keys:
                keys.append(key)
            out.append(f"__k{keys.index(key)}")
            continue
        if t.type in (tokenize.NEWLINE, tokenize.NL, tokenize.ENDMARKER, tokenize.INDENT, tokenize.DEDENT):
            i += 1
            continue
        out.append(t.string)
        i += 1
    source = " ".join(out)
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        raise InvalidValue("where", f"{text!r} does not parse ({exc.msg})") from None
    for node in ast.walk(tree):
        if not isinstance(node, _NODES):
            what = type(node).__name__.lower()
            raise InvalidValue("where", f"{text!r}: {what} is not allowed (comparisons of keys with numbers or "
                                        "strings, and, or, not)")
    return Where(text, tuple(keys), compile(tree, "<where>", "eval"))


def select(where: str | Where, configs: list[Mapping[str, Any]]) -> list[int]:
    """Indices of the configurations ``where`` selects; its keys must be known to some run."""
    w = parse_where(where) if isinstance(where, str) else where
    w.check_keys(dict.fromkeys(k for c in configs for k in c))
    return [i for i, c in enumerate(configs) if w(c)]

