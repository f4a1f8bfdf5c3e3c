"""A fast, strict reader for the one-line statements that make up almost all of a RoboDK program.

`ast.parse` of a 100 000-move file takes tens of seconds (and the memory of millions of nodes), yet
nearly every line is `r.MoveJ(p(...),[...],[...])` or a `r._TargetName = ...` assignment. This module
recognises exactly such lines: a name, a method call or target-name assignment, and literal
arguments (numbers, None/True/False, one-line strings, lists of numbers, pose calls with numbers)
that all close on the same line. Every other line is left to `ast`. Nothing is ever evaluated.

`split(lines)` returns the items in order: ("call", line, obj, method, args), ("attr", line, obj,
attr, value) or ("code", first_line, last_line) for runs of other lines. The caller parses each
run with `ast`; if a run does not parse on its own (a string or bracket left open across lines),
the whole file must be parsed with `ast` instead, which `split` signals by returning None.
"""
from __future__ import annotations

import ast
import re

_TOKEN = re.compile(r"""
    \s*(?:
      (?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.]))
    | (?P<str>[rR]?(?:\"\"\"(?:[^"\\]|"(?!""))*\"\"\"|'''(?:[^'\\]|'(?!''))*'''|"[^"\\\n]*"|'[^'\\\n]*'))
    | (?P<name>[A-Za-z_]\w*)
    | (?P<op>[()\[\],.=])
    | (?P<comment>\#.*)
    )""", re.X)
_CONSTANTS = {"None": None, "True": True, "False": False}


class _NotFast(Exception):
    pass


def _tokens(line: str):
    pos, end, out = 0, len(line.rstrip()), []
    while pos < end:
        m = _TOKEN.match(line, pos)
        if m is None or m.end() == pos:
            raise _NotFast
        pos = m.end()
        kind = m.lastgroup
        if kind == "comment":
            break
        out.append((kind, m.group(kind)))
    return out


def _string(text: str) -> str:
    raw = text[0] in "rR"
    body = text[1:] if raw else text
    if body.startswith(('"""', "'''")):
        body = body[3:-3]
    else:
        body = body[1:-1]
    if not raw and "\\" in body:
        raise _NotFast
    return body


class _Parser:
    def __init__(self, toks, pose_names):
        self.toks, self.i, self.pose_names = toks, 0, pose_names

    def peek(self, value=None):
        if self.i >= len(self.toks):
            return None
        tok = self.toks[self.i]
        return tok if value is None or tok[1] == value else None

    def take(self, value=None, kind=None):
        tok = self.peek()
        if tok is None or (value is not None and tok[1] != value) or (kind is not None and tok[0] != kind):
            raise _NotFast
        self.i += 1
        return tok

    def value(self):
        kind, text = self.take()
        if kind == "num":
            return float(text) if any(c in text for c in ".eE") else int(text)
        if kind == "str":
            return _string(text)
        if kind == "name":
            if text in _CONSTANTS:
                return _CONSTANTS[text]
            if text in self.pose_names and self.peek("("):
                self.take("(")
                args = self.items(")")
                return ("pose", self.pose_names[text], args)
            raise _NotFast
        if text == "[":
            return self.items("]")
        raise _NotFast

    def items(self, close):
        out = []
        if self.peek(close):
            self.take(close)
            return out
        while True:
            out.append(self.value())
            tok = self.take()
            if tok[1] == close:
                return out
            if tok[1] != ",":
                raise _NotFast


_NUM = r"[-+]?(?:(?:[1-9]\d*|0)(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_NUMS = re.compile(rf"\s*(?:{_NUM}\s*(?:,\s*{_NUM}\s*)*)?")
_POSE = r"(?:None|([A-Za-z_]\w*)\(([^()\[\]\n]*)\))"
_LIST = r"\[([^\[\]\n]*)\]"
_CONF = r"(?:None|\[([^\[\]\n]*)\])"
_C = r"\s*,\s*"
# The moves RoboDK writes, matched whole: r.MoveJ(p(...),[...],[...]) and r.MoveC(p(...),[...],p(...),[...],...)
_MOVE = re.compile(rf"([A-Za-z_]\w*)\.(MoveJ|MoveL)\({_POSE}{_C}{_LIST}{_C}{_CONF}\)\s*(?:#.*)?")
_MOVEC = re.compile(rf"([A-Za-z_]\w*)\.(MoveC)\({_POSE}{_C}{_LIST}{_C}{_POSE}{_C}{_LIST}{_C}{_CONF}{_C}{_CONF}\)\s*(?:#.*)?")


def _numbers(text: str | None):
    if text is None:
        return None
    if _NUMS.fullmatch(text) is None:
        raise _NotFast
    return [float(v) for v in text.split(",")] if text.strip() else []


def _move(line: str, pose_names: dict):
    """The common move lines by one regular expression each (a few microseconds a line)."""
    m = _MOVE.fullmatch(line)
    if m is not None:
        obj, method, fn, pose, joints, conf = m.groups()
        poses_ = [(fn, pose)]
        rest = [_numbers(joints), _numbers(conf)]
    else:
        m = _MOVEC.fullmatch(line)
        if m is None:
            return None
        obj, method, fn1, pose1, j1, fn2, pose2, j2, c1, c2 = m.groups()
        poses_ = [(fn1, pose1), (fn2, pose2)]
        rest = [_numbers(j1), _numbers(j2), _numbers(c1), _numbers(c2)]
    built = []
    for fn, args in poses_:
        if fn is None:
            built.append(None)
        elif fn in pose_names:
            built.append(("pose", pose_names[fn], _numbers(args)))
        else:
            raise _NotFast
    if method == "MoveC":
        args = [built[0], rest[0], built[1], rest[1], rest[2], rest[3]]
    else:
        args = [built[0], rest[0], rest[1]]
    return ("call", obj, method, args)


def parse_line(line: str, pose_names: dict):
    """('call', obj, method, args) or ('attr', obj, attr, value) for a fast line, else None.

    Poses come back as ('pose', kind, args) for the caller to build.
    """
    if not line or line[0] in " \t" or line.rstrip().endswith("\\"):
        return None
    if ".Move" in line:
        try:
            found = _move(line, pose_names)
        except _NotFast:
            found = None
        if found is not None:
            return found
    try:
        toks = _tokens(line)
        if len(toks) < 4 or toks[0][0] != "name" or toks[1][1] != "." or toks[2][0] != "name":
            return None
        p = _Parser(toks, pose_names)
        p.i = 3
        obj, member = toks[0][1], toks[2][1]
        if toks[3][1] == "(":
            p.take("(")
            args = p.items(")")
            kind = "call"
        elif toks[3][1] == "=":
            p.take("=")
            args = p.value()
            kind = "attr"
        else:
            return None
        if p.i != len(toks):
            return None
        return (kind, obj, member, args)
    except _NotFast:
        return None


def split(lines: list[str], pose_names: dict, fast_objects: set[str]):
    """Items in file order, or None when a run of other lines does not parse on its own."""
    items = []
    start = None
    for number, line in enumerate(lines, start=1):
        fast = parse_line(line, pose_names) if line[:1].isalpha() else None
        if fast is not None and fast[1] in fast_objects:
            if start is not None:
                items.append(("code", start, number - 1))
                start = None
            items.append((fast[0], number, *fast[1:]))
        elif start is None:
            start = number
    if start is not None:
        items.append(("code", start, len(lines)))
    return items


def parse_run(lines: list[str], first: int, last: int, file: str) -> ast.Module:
    """ast of lines first..last (1-based), with the file's line numbers. Raises SyntaxError."""
    tree = ast.parse("\n".join(lines[first - 1:last]), filename=file)
    if first > 1:
        ast.increment_lineno(tree, first - 1)
    return tree
