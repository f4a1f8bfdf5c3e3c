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
from keyword import iskeyword

import numpy as np

from . import poses

_TOKEN = re.compile(r"""
    [ \t]*(?:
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
    pos, end, out = 0, len(line.rstrip(" \t")), []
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
            if not any(c in text for c in ".eE"):
                if text.lstrip("+-")[:1] == "0" and text.lstrip("+-0"):
                    raise _NotFast  # 01: not a Python number
                return int(text)
            return float(text)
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
_NUMS = re.compile(rf"[ \t]*(?:{_NUM}[ \t]*(?:,[ \t]*{_NUM}[ \t]*)*)?")
_POSE = r"(?:None|([A-Za-z_]\w*)\(([^()\[\]\n]*)\))"
_LIST = r"\[([^\[\]\n]*)\]"
_CONF = r"(?:None|\[([^\[\]\n]*)\])"
_C = r"[ \t]*,[ \t]*"  # Python's blanks inside a line (U+00A0 and the like are not Python)
# The moves RoboDK writes, matched whole: r.MoveJ(p(...),[...],[...]) and r.MoveC(p(...),[...],p(...),[...],...)
_MOVE = re.compile(rf"([A-Za-z_]\w*)\.(MoveJ|MoveL)\({_POSE}{_C}{_LIST}{_C}{_CONF}\)[ \t]*(?:#.*)?")
_MOVEC = re.compile(rf"([A-Za-z_]\w*)\.(MoveC)\({_POSE}{_C}{_LIST}{_C}{_POSE}{_C}{_LIST}{_C}{_CONF}{_C}{_CONF}\)[ \t]*(?:#.*)?")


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


def parse_line(line: str, pose_names: dict, moves: bool = True):
    """('call', obj, method, args) or ('attr', obj, attr, value) for a fast line, else None.

    Poses come back as ('pose', kind, args) for the caller to build. `moves=False`: the caller has tried
    the move expressions already.
    """
    if not line or line[0] in " \t" or line.rstrip().endswith("\\"):
        return None
    if moves and ".Move" in line:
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
        if iskeyword(member):  # r.None(...) is not Python
            return None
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
    """Items in file order. Move lines are read in bulk (see _Moves); a move line whose numbers are not
    all finite is left to `ast`, so that it gets the full reader's message."""
    fast_lines: dict[int, tuple] = {}
    moves = _Moves(pose_names, fast_lines)
    attr = _ATTR.fullmatch
    for number, line in enumerate(lines, start=1):
        if not line[:1].isalpha():
            continue
        if ".Move" in line and moves.add(number, line, fast_objects):
            continue
        m = attr(line)
        if m is not None and not iskeyword(m.group(2)):  # r._TargetName = r"""name""", in one match
            fast = ("attr", m.group(1), m.group(2), next(g for g in m.groups()[2:] if g is not None))
        else:
            fast = parse_line(line, pose_names, moves=False)
        if fast is not None and fast[1] in fast_objects:
            fast_lines[number] = (fast[0], number, *fast[1:])
    moves.flush()
    items = []
    start = None
    for number in range(1, len(lines) + 1):
        fast = fast_lines.get(number)
        if fast is not None:
            if start is not None:
                items.append(("code", start, number - 1))
                start = None
            items.append(fast)
        elif start is None:
            start = number
    if start is not None:
        items.append(("code", start, len(lines)))
    return items


# NAME.ATTR = a one-line string without backslashes or inner quotes: what the tokenizer makes of it, at once
_ATTR = re.compile(r"""([A-Za-z_]\w*)\.([A-Za-z_]\w*)[ \t]*=[ \t]*(?:[rR]?\"\"\"([^"\\]*)\"\"\"|[rR]?'\'\'([^'\\]*)\'\'\'"""
                   r"""|[rR]?"([^"\\\n]*)"|[rR]?'([^'\\\n]*)')[ \t]*""")


class _Moves:
    """The move lines of a file, read together: one regular expression match per line, then every number
    of a block of moves checked by one match and converted by one call, and the p(...) poses built as one
    array (the same arithmetic as poses.posepp, with Python's own sin and cos), so a move costs a few
    microseconds instead of the tens that building each value and matrix one at a time takes.

    A block is converted as soon as it is full, so that only one block's texts are held at a time. A
    move whose poses are all p(...) (or None) and whose numbers are all finite becomes ('move', obj,
    method, args) with its poses built (read-only (4,4) views of one array per block), joints and
    configurations as tuples of floats: nothing is left for the reader to check. Others become ('call',
    ...) items with ('pose', kind, numbers) placeholders, or are left to `ast`."""

    def __init__(self, pose_names: dict, out: dict):
        self.pose_names = pose_names
        self.out = out  # line -> item, filled a block at a time
        self.found: list[tuple] = []  # (line, obj, method, pose functions, number texts)
        self.shared: dict[tuple, tuple] = {}  # configurations, nearly all alike: one tuple each

    def add(self, number: int, line: str, fast_objects: set[str]) -> bool:
        if "\\" in line and line.rstrip().endswith("\\"):
            return False
        m = _MOVE.fullmatch(line)
        if m is not None:
            obj, method, fn, pose, joints, conf = m.groups()
            if fn is not None and fn not in self.pose_names:
                return False
            fns, texts = (fn,), (pose, joints, conf)
        else:
            m = _MOVEC.fullmatch(line)
            if m is None:
                return False
            obj, method, fn1, pose1, j1, fn2, pose2, j2, c1, c2 = m.groups()
            if (fn1 is not None and fn1 not in self.pose_names) or (fn2 is not None and fn2 not in self.pose_names):
                return False
            fns, texts = (fn1, fn2), (pose1, j1, pose2, j2, c1, c2)
        if obj not in fast_objects:
            return False
        if " " in line or "\t" in line:  # p( ) and [ ] hold no number
            texts = tuple(t if t is None or t.strip(" \t") else "" for t in texts)
        self.found.append((number, obj, method, fns, texts))
        if len(self.found) >= BLOCK_MOVES:
            self.flush()
        return True

    def flush(self) -> None:
        """Convert the moves found so far into items."""
        if self.found:
            self.out.update(self._block(self.found))
            self.found = []

    def _block(self, found: list[tuple]) -> dict[int, tuple]:
        groups = [t for *_, texts in found for t in texts if t]
        joined = ",".join(groups)
        if " " in joined or "\t" in joined:  # spaces around the numbers, as Python allows them
            joined = _COMMA.sub(",", ",".join([t.strip(" \t") for t in groups]))
        if not _plain_numbers(joined):
            return self._one_by_one(found)
        values = _decimals(joined)
        if values is None:
            try:  # float() of each number, as one call
                values = np.array(list(map(float, joined.split(","))) if joined else [], dtype=np.float64)
            except ValueError:
                return self._one_by_one(found)
        del joined
        counts = iter([t.count(",") + 1 for t in groups])
        del groups
        # moves of one layout (which groups are there and how many numbers each holds) are cut at once
        layouts: dict[tuple, list[int]] = {}
        starts = []
        at = 0
        for k, (_, _, method, fns, texts) in enumerate(found):
            sizes = tuple([None if t is None else next(counts) if t else 0 for t in texts])
            layouts.setdefault((method, fns, sizes), []).append(k)
            starts.append(at)
            at += sum([n for n in sizes if n])
        starts = np.asarray(starts, dtype=np.int64)
        out = {}
        for (method, fns, sizes), members in layouts.items():
            width = sum(n for n in sizes if n)
            rows = values[starts[members][:, None] + np.arange(width)] if width else np.zeros((len(members), 0))
            sound = np.isfinite(rows).all(axis=1)  # a line with inf or nan is read one value at a time
            for k in np.flatnonzero(~sound).tolist():
                out.update(self._one_by_one([found[members[k]]]))
            if not sound.all():
                members = [k for k, ok in zip(members, sound.tolist()) if ok]
                rows = rows[sound]
            if members:
                out.update(self._layout(found, method, fns, sizes, members, rows))
        return out

    def _layout(self, found, method, fns, sizes, members, rows) -> dict[int, tuple]:
        """Items of the moves of one layout, whose numbers (rows) are all finite: one column per argument."""
        slots = _POSE_SLOTS[method]
        kinds = [self.pose_names[fns[slots.index(k)]] if k in slots and n is not None else None
                 for k, n in enumerate(sizes)]
        bulk = all(kind in (None, "posepp") and (kind is None or n == 6) for kind, n in zip(kinds, sizes)
                   if n is not None)
        columns, cut = [], 0
        for n, pose_kind in zip(sizes, kinds):
            if n is None:
                columns.append([None] * len(members))
                continue
            part = rows[:, cut:cut + n]
            cut += n
            if bulk and pose_kind == "posepp":
                built = poses.posepp_batch(part)
                built.setflags(write=False)
                columns.append(list(built))  # (4,4) views of the one array
            elif bulk:  # joints, or a configuration (nearly all alike: one tuple each)
                values = list(map(tuple, part.tolist()))
                if n <= 3 and len(self.shared) < MAX_SHARED:
                    values = [self.shared.setdefault(v, v) for v in values]
                columns.append(values)
            elif pose_kind is not None:  # another pose function, or another count: the reader builds it
                columns.append([("pose", pose_kind, v) for v in part.tolist()])
            else:
                columns.append(part.tolist())
        lines = [found[k][0] for k in members]
        obj = [found[k][1] for k in members]
        if bulk:
            return {line: ("move", line, o, method, args) for line, o, args in zip(lines, obj, zip(*columns))}
        return {line: ("call", line, o, method, list(args)) for line, o, args in zip(lines, obj, zip(*columns))}

    def _one_by_one(self, found: list[tuple]) -> dict[int, tuple]:
        """The slow way, when some move's numbers do not pass the check in bulk."""
        out = {}
        for number, obj, method, fns, texts in found:
            try:
                args = []
                for k, text in enumerate(texts):
                    values = _numbers(text)
                    slot = _POSE_SLOTS[method]
                    if k in slot and values is not None:
                        args.append(("pose", self.pose_names[fns[slot.index(k)]], values))
                    else:
                        args.append(values)
            except _NotFast:
                continue
            out[number] = ("call", number, obj, method, args)
        return out


BLOCK_MOVES = 5_000  # a block's texts and arrays take some 10 MB
MAX_SHARED = 4096  # distinct configurations kept to share (RoboDK writes a handful)
_COMMA = re.compile(r"[ \t]*,[ \t]*")
_PLAIN = np.zeros(256, bool)
_PLAIN[np.frombuffer(b"0123456789.,+-eE", np.uint8)] = True
_DIGIT = np.zeros(257, bool)  # index 256: past the end
_DIGIT[np.frombuffer(b"0123456789", np.uint8)] = True


_POW10 = np.array([10.0 ** k for k in range(16)])  # all exact
_UNITS = 10 ** np.arange(16, dtype=np.int64)


def _decimals(joined: str) -> np.ndarray | None:
    """float() of every comma-separated number of `joined` (which passed _plain_numbers), to the bit, for
    numbers written as [sign] digits [. digits] with at most 15 digits: the digits as one integer M < 2**53
    and 10**k (k <= 15) are exact floats, so M / 10**k is the correctly rounded value float() gives. None
    for anything else (exponents, longer numbers, malformed text): the caller uses float() then.

    Only the checks look at every character; the value is made from the digits alone, each times the power
    of ten of its place in its number."""
    if not joined:
        return np.zeros(0)
    b = np.frombuffer(joined.encode("ascii"), np.uint8)
    if b[0] == 44 or b[-1] == 44 or np.any((b | 32) == 101):  # an empty number, or an exponent
        return None
    ends = np.flatnonzero(b == 44)  # the commas
    starts = np.concatenate([[0], ends + 1])
    stops = np.append(ends, len(b))  # one past each number's last character
    signed = (b == 43) | (b == 45)
    if np.count_nonzero(signed) != np.count_nonzero(signed[starts]):  # a sign only in front
        return None
    dots = np.flatnonzero(b == 46)
    holder = np.searchsorted(stops, dots)  # the number each point is in
    if holder.size and np.any(np.diff(holder) == 0):  # two points in one number
        return None
    has_sign = signed[starts]
    count = stops - starts - has_sign  # digits: every other character of a number is one
    count[holder] -= 1
    if count.min() < 1 or count.max() > 15:
        return None
    digit = b - 48  # a digit's value; other characters wrap around past 9
    digits = digit[digit < 10].astype(np.int64)
    count = count.astype(np.int32)  # (int32: np.repeat of int64 is several times slower)
    last = np.cumsum(count, dtype=np.int32) - 1  # each number's last digit among the digits
    place = np.repeat(last, count) - np.arange(len(digits), dtype=np.int32)  # digits after this one in its number
    mantissa = np.add.reduceat(digits * _UNITS[place], np.concatenate([[0], last[:-1] + 1]))
    places = np.zeros(len(starts), np.int64)
    places[holder] = stops[holder] - dots - 1
    values = mantissa / _POW10[places]
    negative = b[starts] == 45
    values[negative] = -values[negative]
    return values


def _plain_numbers(joined: str) -> bool:
    """Whether float() reads every comma-separated number of `joined` exactly as Python reads the literal:
    only digits, signs, points and exponents (no spaces, no names such as inf), and no integer with a
    leading zero (01 is not a Python number; float() would read it). Checked on the bytes at once."""
    if not joined:
        return True
    if not joined.isascii():
        return False
    b = np.frombuffer(joined.encode("ascii"), np.uint8)
    if not _PLAIN[b].all():
        return False
    padded = np.empty(len(b) + 2, np.uint8)  # a number starts after a comma, past its sign
    padded[:-2], padded[-2:] = b, 44
    start = np.concatenate([[0], np.flatnonzero(b == 44) + 1])
    start += (padded[start] == 43) | (padded[start] == 45)
    return not np.any((padded[start] == 48) & _DIGIT[padded[start + 1]])


# Which number groups of a matched move line are poses: MoveJ/L (pose, joints, conf), MoveC (pose1, joints1,
# pose2, joints2, conf1, conf2)
_POSE_SLOTS = {"MoveJ": (0,), "MoveL": (0,), "MoveC": (0, 2)}


def parse_run(lines: list[str], first: int, last: int, file: str) -> ast.Module:
    """ast of lines first..last (1-based), with the file's line numbers. Raises SyntaxError."""
    tree = ast.parse("\n".join(lines[first - 1:last]), filename=file)
    if first > 1:
        ast.increment_lineno(tree, first - 1)
    return tree
