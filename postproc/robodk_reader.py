"""Read a RoboDK intermediate program with Python's `ast`, never running it.

RoboDK writes a Python file that builds `r = RobotPost(...)` and calls its methods in program order.
Both shapes seen in the wild are read: today's (`p(x,y,z,a,b,c)` poses, `ProgStart`) and the 2017
one (`robot = RobotPost(...)`, `Pose([...])`, no `ProgStart`). Arguments must be literals (numbers,
strings, lists, poses); anything else in the file (function definitions, loops, `os.system(...)`,
`open(...)`) is reported with its line and not run. A top-level `raise` ends the program there, as
it would in RoboDK: that is how the trial licence cuts generation short.
"""
from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np

from runtime.cliutil import decode_text, read_capped
from runtime.errors import EXIT_USAGE, UserError

from . import poses, robodk_lines
from .program import (ERROR, NOTE, WARNING, Call, Comment, Diagnostic, Message, Move, Pause, Program,
                      RawCode, SetFrame, SetOutput, SetSpeed, SetTool, SetZone, SourceStatement, Subprogram,
                      Target, Unsupported, WaitInput, quoted, shorten)

# RobotPost methods: parameter names in order, and how many are required.
METHODS: dict[str, tuple[tuple[str, ...], int]] = {
    "ProgStart": (("progname",), 1),
    "ProgFinish": (("progname",), 0),
    "ProgSave": (("folder", "progname", "ask_user", "show_result"), 0),
    "ProgSendRobot": (("robot_ip", "remote_path", "ftp_user", "ftp_pass"), 0),
    "MoveJ": (("pose", "joints", "conf_RLF"), 2),
    "MoveL": (("pose", "joints", "conf_RLF"), 2),
    "MoveC": (("pose1", "joints1", "pose2", "joints2", "conf_RLF_1", "conf_RLF_2"), 4),
    "setFrame": (("pose", "frame_id", "frame_name"), 1),
    "setTool": (("pose", "tool_id", "tool_name"), 1),
    "Pause": (("time_ms",), 1),
    "setSpeed": (("speed_mms",), 1),
    "setAcceleration": (("accel_mmss",), 1),
    "setSpeedJoints": (("speed_degs",), 1),
    "setAccelerationJoints": (("accel_degss",), 1),
    "setZoneData": (("zone_mm",), 1),
    "setDO": (("io_var", "io_value"), 2),
    "setAO": (("io_var", "io_value"), 2),
    "waitDI": (("io_var", "io_value", "timeout_ms"), 2),
    "RunCode": (("code", "is_function_call"), 1),
    "RunMessage": (("message", "iscomment"), 1),
    "addline": (("newline",), 1),
    "addlog": (("newline",), 1),
}
SPEED_METHODS = {"setSpeed": "linear", "setAcceleration": "linear_accel", "setSpeedJoints": "joint",
                 "setAccelerationJoints": "joint_accel"}
# Names a pose may be built with; the meaning of `Pose` depends on its arguments (see _pose).
POSE_FUNCTIONS = {"p": "posepp", "PosePP": "posepp", "KUKA_2_Pose": "posepp", "Pose": "Pose",
                  "xyzrpw_2_pose": "xyzrpw", "transl": "transl", "Mat": "Mat", "eye": "eye"}
ROBODK_MODULES = ("robodk", "robodk.robomath", "robomath", "robodk.robodk")
CALL_NAME = re.compile(r"^\s*([A-Za-z_][A-Za-z_0-9]*)\s*(\((.*)\))?\s*;?\s*$", re.S)


def call_target(code: str) -> tuple[str, str | None]:
    """(program name, arguments or None) of a program call: `Name(1,2)`, or a name as RoboDK writes it,
    which may hold spaces and symbols (`Pick Part`)."""
    m = CALL_NAME.match(code)
    if m is None:
        return code.strip(), None
    args = m.group(3).strip() if m.group(2) else None
    return m.group(1), args or None


class NotLiteral(Exception):
    """An argument that could only be known by running code."""

    def __init__(self, node: ast.AST, why: str = "is not a literal"):
        super().__init__(why)
        self.node = node
        self.why = why


def decode(data: bytes, file: str) -> tuple[str, Diagnostic | None]:
    """Text of a file: UTF-8 (with or without BOM), else Windows-1252, else Latin-1, saying which."""
    text, encoding, bad = decode_text(data)
    if encoding is None:
        return text, None
    line = data.count(b"\n", 0, bad) + 1
    return text, Diagnostic(line, WARNING, f"file is not UTF-8; read it as {encoding} (check names and messages)")


# A RoboDK program takes about 160 bytes a move: 512 MiB is some three million moves, still a guard
# against /dev/zero (the 64 MiB of other inputs stops a drawing at about 400 000 moves).
MAX_PROGRAM_BYTES = 512 * 1024 * 1024


def read_file(path: str | Path) -> Program:
    try:
        data = read_capped(path, "a RoboDK program", MAX_PROGRAM_BYTES)
    except OSError as exc:
        raise UserError(f"cannot read: {exc.strerror or exc}", file=str(path), exit_code=EXIT_USAGE) from None
    text, note = decode(data, str(path))
    del data  # a big program's bytes are not needed while it is read
    program = read_text(text, str(path))
    if note is not None:
        program.diagnostics.insert(0, note)
    return program


def read_text(text: str, file: str = "<input>") -> Program:
    """Parse the text and build the Program; a file that is not Python raises UserError (exit 2)."""
    reader = _Reader(file, text)
    aliases = {alias: POSE_FUNCTIONS[name] for name, alias in (_ALIAS.findall(text) if _AS.search(text) else ())}
    posts = _post_names(text)
    try:
        items = robodk_lines.split(reader.lines, {**POSE_FUNCTIONS, **aliases}, posts)
        trees = {}
        for item in items:  # every run of other lines must parse on its own, or the whole file is parsed
            if item[0] == "code":
                trees[item[1]] = robodk_lines.parse_run(reader.lines, item[1], item[2], file)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        items = None
    if items is None:
        try:
            trees = {1: ast.parse(text, filename=file)}
        except SyntaxError as exc:
            reason = exc.msg.split(";")[0]  # Python's advice after the ';' is not for our users
            raise UserError(f"not a RoboDK program (invalid Python: {reason})", file=file, line=exc.lineno,
                            exit_code=EXIT_USAGE) from None
        except (ValueError, RecursionError, MemoryError) as exc:
            raise UserError(f"not a RoboDK program ({type(exc).__name__}: {exc})", file=file,
                            exit_code=EXIT_USAGE) from None
        items = [("code", 1, len(reader.lines))]
    return reader.read(items, trees)


_ALIAS = re.compile(r"\b(" + "|".join(POSE_FUNCTIONS) + r")\s+as\s+([A-Za-z_]\w*)")
def _post_names(text: str) -> set[str]:
    """The names `NAME = RobotPost(` binds (the same as _CONSTRUCTOR.findall, without trying every line)."""
    names, k = set(), text.find("RobotPost")
    while k >= 0:
        m = _CONSTRUCTOR.match(text, text.rfind("\n", 0, k) + 1)
        if m is not None:
            names.add(m.group(1))
        k = text.find("RobotPost", k + 1)
    return names


_AS = re.compile(r"\sas\s")  # a quick look for `import ... as`, before the slower _ALIAS
_CONSTRUCTOR = re.compile(r"^([A-Za-z_]\w*)\s*=\s*RobotPost\s*\(", re.M)


class _Reader:
    def __init__(self, file: str, text: str):
        self.file = file
        self.lines = text.splitlines()
        self.program = Program(file=file, kind="robodk", source_lines=self.lines)
        self.post_var: str | None = None
        self.pose_names = dict(POSE_FUNCTIONS)
        self.current: Subprogram | None = None
        self.frame = poses.IDENTITY
        self.tool = poses.IDENTITY
        self.target_name = None
        self.target_name_via = None
        self.pose_defined_line: int | None = None
        self.stopped = False  # after a top-level raise: nothing more runs
        self.started = False  # a ProgStart was seen: today's shape, where every call is inside a program

    # statements
    def read(self, items: list, trees: dict) -> Program:
        for k, item in enumerate(items):
            items[k] = None  # each item's tuples go as it is read (a long program's would double the moves)
            if item[0] == "code":
                for stmt in trees[item[1]].body:
                    self._stmt(stmt)
            else:
                self._fast(*item)
        self._finish()
        return self.program

    def _stmt(self, stmt: ast.stmt) -> None:
        if self.stopped:
            self._statement(stmt, WARNING, "not reached: the program stops at the raise above")
        elif isinstance(stmt, ast.Raise):
            self._raise(stmt)
            self.stopped = True
        else:
            self._top(stmt)

    def _fast(self, kind: str, line: int, obj: str, member: str, args) -> None:
        """A one-line call or target-name assignment read by robodk_lines (no ast needed)."""
        if self.stopped or obj != self.post_var:
            return self._slow_line(line)
        if kind == "move":  # read in bulk: poses built, every number a finite float
            if member == "MoveC":
                return self._m_MoveC(dict(zip(METHODS[member][0], args)), line, member, True)
            pose, joints, conf = args  # what _m_MoveJ does, without the checks (a move costs this much)
            name = self.target_name
            self.target_name = None
            if name is not None and not isinstance(name, str):
                name = str(name)
            return self._add(Move(member[-1], Target(joints, pose, self.frame, self.tool, name, conf), None, line,
                                  member))
        try:
            values = _built(args)
        except (ValueError, TypeError):
            return self._slow_line(line)
        if kind == "attr":
            return self._attribute_value(member, values, line)
        if member not in METHODS:
            self._add(Unsupported(f"RobotPost has no method {member}; not converted", WARNING, line, member))
            return
        params, required = METHODS[member]
        if len(values) > len(params):
            self._add(Unsupported(f"{member}: takes at most {len(params)} arguments, got {len(values)}", ERROR,
                                  line, member))
            return
        if len(values) < required:
            self._add(Unsupported(f"{member}: missing argument {params[len(values)]}", ERROR, line, member))
            return
        self._dispatch(member, dict(zip(params, values)), line)

    def _slow_line(self, line: int) -> None:
        try:
            tree = robodk_lines.parse_run(self.lines, line, line, self.file)
        except SyntaxError as exc:  # Python's own limits, e.g. an integer of more than 4300 digits
            self._add(Unsupported(f"cannot read this line: {exc.msg.split(';')[0]}", ERROR, line))
            return
        except (ValueError, RecursionError, MemoryError) as exc:
            self._add(Unsupported(f"cannot read this line ({type(exc).__name__})", ERROR, line))
            return
        for stmt in tree.body:
            self._stmt(stmt)

    def _text(self, line: int) -> str:
        text = self.lines[line - 1].strip() if 0 < line <= len(self.lines) else ""
        return shorten(text, 120)

    def _statement(self, node, severity: str | None = None, message: str | None = None) -> None:
        line = node if isinstance(node, int) else node.lineno
        stmt = SourceStatement(line, self._text(line))
        if severity is not None:
            stmt.diagnostics.append(Diagnostic(line, severity, message))
        self.program.statements.append(stmt)

    def _not_run(self, node: ast.stmt, what: str) -> None:
        inner = sorted({n.lineno for n in ast.walk(node) if self._is_post_call(n)})  # walk is breadth-first
        if not inner:
            self._statement(node, WARNING, f"{what} is not run")
            return
        lines = ("line " if len(inner) == 1 else "lines ") + ", ".join(str(n) for n in inner[:5]) \
            + (", ..." if len(inner) > 5 else "")
        self._statement(node, ERROR, f"{what} is not run, so the RobotPost calls inside it ({lines}) are not "
                                     f"converted: run the file with `postproc --execute` (it runs the code) to "
                                     f"convert them")

    def _top(self, stmt: ast.stmt) -> None:
        if isinstance(stmt, (ast.Import, ast.ImportFrom)):
            self._import(stmt)
        elif isinstance(stmt, ast.Try) and all(isinstance(s, (ast.Import, ast.ImportFrom))
                                               for s in _try_statements(stmt)):
            for s in _try_statements(stmt):
                self._import(s, record=False)
            self._statement(stmt)
        elif isinstance(stmt, ast.FunctionDef) and stmt.name == "Pose":
            self.pose_defined_line = stmt.lineno  # the 2017 files define Pose([x,y,z,a,b,c]) themselves
            self._statement(stmt, NOTE, "the file's own Pose() is read as RoboDK's PosePP convention, not run")
        elif isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            kind = "class" if isinstance(stmt, ast.ClassDef) else "function"
            self._not_run(stmt, f"{kind} definition {stmt.name!r}")
        elif isinstance(stmt, ast.Assign) and self._assign(stmt):
            pass
        elif isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Call):
            self._expr_call(stmt)
        elif isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str):
            self._statement(stmt)  # a docstring
        else:
            self._not_run(stmt, _describe(stmt))

    def _import(self, stmt: ast.stmt, record: bool = True) -> None:
        if isinstance(stmt, ast.ImportFrom) and stmt.module in ROBODK_MODULES:
            for alias in stmt.names:
                if alias.name in POSE_FUNCTIONS:
                    self.pose_names[alias.asname or alias.name] = POSE_FUNCTIONS[alias.name]
        if record:
            self._statement(stmt)

    def _expr_call(self, stmt: ast.Expr) -> None:
        call = stmt.value
        func = call.func
        if self._is_post_call(call):
            self._method(func.attr, call, stmt)
        elif _dotted(func) in ("sys.path.append", "sys.path.insert", "print", "sys.stdout.flush"):
            self._statement(stmt)  # the header's path set-up and "Total instructions"; nothing to run
        else:
            self._not_run(stmt, f"call {_dotted(func) or shorten(ast.unparse(func), 60)}(...)")

    def _is_post_call(self, node: ast.AST) -> bool:
        return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and isinstance(node.func.value, ast.Name) and node.func.value.id == self.post_var
                and self.post_var is not None)

    def _assign(self, stmt: ast.Assign) -> bool:
        if len(stmt.targets) != 1:
            return False
        target, value = stmt.targets[0], stmt.value
        if (isinstance(target, ast.Name) and isinstance(value, ast.Call) and isinstance(value.func, ast.Name)
                and value.func.id == "RobotPost"):
            self._constructor(target.id, value, stmt)
            return True
        if (isinstance(target, ast.Attribute) and isinstance(target.value, ast.Name)
                and target.value.id == self.post_var and self.post_var is not None):
            self._attribute(target.attr, value, stmt)
            return True
        return False

    def _constructor(self, name: str, call: ast.Call, stmt: ast.stmt) -> None:
        if self.post_var is not None:
            self._statement(stmt, WARNING, "a second RobotPost is ignored; calls go to the first")
            return
        self.post_var = name
        try:
            args = [_literal(a, self.pose_names) for a in call.args[:3]]
        except (NotLiteral, RecursionError):
            args = []
        self._robot(args, stmt)

    def _robot(self, args: list, stmt) -> None:
        """RobotPost(post, robot name, axes): the robot the program was made for."""
        if len(args) >= 2 and isinstance(args[1], str):
            self.program.robot_name = args[1]
        if len(args) >= 3 and isinstance(args[2], int):
            self.program.robot_axes = args[2]
        diag = None
        if self.program.robot_axes not in (None, 5):
            diag = (WARNING, f"the program was generated for a {self.program.robot_axes}-axis robot"
                             f" ({self.program.robot_name}); this arm has 5 axes")
        self._statement(stmt, *(diag or (None, None)))

    def _attribute(self, attr: str, value: ast.AST, stmt: ast.stmt) -> None:
        try:
            name = _literal(value, self.pose_names)
        except (NotLiteral, RecursionError):
            name = None
        self._attribute_value(attr, name, stmt.lineno)

    def _attribute_value(self, attr: str, value, line: int) -> None:
        if attr in ("_TargetName", "_TargetNameVia"):
            if attr == "_TargetName":
                self.target_name = value
            else:
                self.target_name_via = value
            self._statement(line)
        elif attr in ("_PoseTrack", "_PoseTurntable"):
            self._statement(line, WARNING, f"{attr}: this arm has no external axes; ignored")
        else:
            self._statement(line, WARNING, f"attribute {attr} is not used by this post; ignored")

    def _raise(self, stmt: ast.Raise) -> None:
        message = ""
        exc = stmt.exc
        if isinstance(exc, ast.Call) and exc.args and isinstance(exc.args[0], ast.Constant):
            message = str(exc.args[0].value).strip().splitlines()[0] if str(exc.args[0].value).strip() else ""
        self.program.incomplete = True
        if "licen" in message.lower():
            why = f"RoboDK stopped generating the program here (licence limit): {shorten(message, 100)}"
        else:
            why = "the file raises an exception here" + (f" ({shorten(message, 100)})" if message else "")
        self._statement(stmt, ERROR, why + "; the program is incomplete")

    # RobotPost calls
    def _method(self, name: str, call: ast.Call, stmt: ast.stmt) -> None:
        line = stmt.lineno
        if name not in METHODS:
            self._add(Unsupported(f"RobotPost has no method {name}; not converted", WARNING, line, name))
            return
        try:
            args = self._bind(name, call)
        except NotLiteral as exc:
            self._add(Unsupported(f"{name}: argument {quoted(shorten(ast.unparse(exc.node), 60))} {exc.why}; "
                                  f"this call is not converted", ERROR, line, name))
            return
        except ValueError as exc:
            self._add(Unsupported(f"{name}: {exc}", ERROR, line, name))
            return
        except RecursionError:  # ast.parse takes a few thousand nested operators that _literal cannot
            self._add(Unsupported(f"{name}: an argument is nested too deeply; this call is not converted", ERROR,
                                  line, name))
            return
        self._dispatch(name, args, line)

    def _dispatch(self, name: str, args: dict, line: int) -> None:
        handler = getattr(self, "_m_" + name)
        try:
            handler(args, line, name)
        except ValueError as exc:
            self._add(Unsupported(f"{name}: {exc}", ERROR, line, name))

    def _bind(self, name: str, call: ast.Call) -> dict:
        params, required = METHODS[name]
        if any(isinstance(a, ast.Starred) for a in call.args) or any(k.arg is None for k in call.keywords):
            raise NotLiteral(call, "unpacks arguments (*args/**kwargs), which would have to be run")
        if len(call.args) > len(params):
            raise ValueError(f"takes at most {len(params)} arguments, got {len(call.args)}")
        bound = {p: _literal(a, self.pose_names) for p, a in zip(params, call.args)}
        for kw in call.keywords:
            if kw.arg in params:
                bound[kw.arg] = _literal(kw.value, self.pose_names)
            else:  # RoboDK's post would fail on it; the call is converted without it
                self.program.diagnostics.append(Diagnostic(
                    call.lineno, WARNING, f"{name}: unknown argument {shorten(kw.arg, 40)}= is ignored "
                                          f"({name} takes {', '.join(params)})"))
        missing = [p for p in params[:required] if p not in bound]
        if missing:
            raise ValueError(f"missing argument {missing[0]}")
        return bound

    def executed_call(self, method: str, args: list, kwargs: dict, line: int) -> None:
        """One call a run of the file made (postproc --execute), converted as if it had been read."""
        if method == "RobotPost":
            if self.post_var is None:
                self.post_var = "r"
                self._robot(args, line)
            return
        if method.startswith("="):
            return self._attribute_value(method[1:], args[0] if args else None, line)
        if method not in METHODS:
            self._add(Unsupported(f"RobotPost has no method {method}; not converted", WARNING, line, method))
            return
        params, required = METHODS[method]
        if len(args) > len(params):
            self._add(Unsupported(f"{method}: takes at most {len(params)} arguments, got {len(args)}", ERROR, line,
                                  method))
            return
        bound = dict(zip(params, args))
        bound.update((k, v) for k, v in kwargs.items() if k in params)
        missing = [p for p in params[:required] if p not in bound]
        if missing:
            self._add(Unsupported(f"{method}: missing argument {missing[0]}", ERROR, line, method))
            return
        self._dispatch(method, bound, line)

    def _add(self, instruction) -> None:
        if self.current is None and self.started:  # after a ProgFinish: outside any program
            if isinstance(instruction, Unsupported):
                self._add_loose(instruction.line, instruction.call, instruction.severity, instruction.reason)
            else:
                self._add_loose(instruction.line, instruction.call, ERROR if isinstance(instruction, Move) else WARNING,
                                f"{instruction.call} outside any program (after ProgFinish, before ProgStart); "
                                "not converted")
            return
        if self.current is None:  # the 2017 shape has no ProgStart; ProgFinish names the program
            self.current = Subprogram("", instruction.line)
            self.program.subprograms.append(self.current)
        self.current.instructions.append(instruction)

    def _m_ProgStart(self, a, line, call):
        name = _name(a["progname"])
        if self.current is not None and not self.current.finished:
            self.program.diagnostics.append(
                Diagnostic(line, WARNING, f"program {self.current.name or '(unnamed)'} has no ProgFinish before "
                                          f"ProgStart {name}"))
            self.current.finished = True
        if self.program.subprogram(name) is not None:
            self.program.diagnostics.append(Diagnostic(line, WARNING, f"a second program named {name}; "
                                                                      f"calls go to the first"))
        self.current = Subprogram(name, line)
        self.started = True
        self.program.subprograms.append(self.current)
        self.current.instructions.append(Comment(f"program {name}", line, call))

    def _m_ProgFinish(self, a, line, call):
        name = _name(a.get("progname", ""))
        if self.current is None or self.current.finished:
            self._add_loose(line, call, WARNING, f"ProgFinish {name} without a ProgStart")
            return
        if not self.current.name:
            self.current.name = name or Path(self.file).stem
        elif name and name != self.current.name:
            self.program.diagnostics.append(
                Diagnostic(line, WARNING, f"ProgFinish {name} closes program {self.current.name}"))
        self.current.instructions.append(Comment(f"end of program {self.current.name}", line, call))
        self.current.finished = True
        self.current = None

    def _add_loose(self, line, call, severity, message):
        self.program.statements.append(SourceStatement(line, self.lines[line - 1].strip(),
                                                       [Diagnostic(line, severity, message)]))

    def _m_ProgSave(self, a, line, call):
        name = a.get("progname")
        if isinstance(name, str) and name:
            self.program.main = _name(name)
        self._add_loose(line, call, NOTE, "ProgSave: the output file is given with -o")

    def _m_ProgSendRobot(self, a, line, call):
        self._add_loose(line, call, WARNING, "ProgSendRobot: send the program with `armctl push` instead")

    def _target(self, pose, joints, conf, name, checked: bool = False) -> Target:
        """`checked`: the bulk reader's pose (an array or None) and joints (a tuple of finite floats)."""
        if checked:
            return Target(joints, pose, self.frame, self.tool, name if name is None or isinstance(name, str)
                          else str(name), conf)
        if pose is not None and not isinstance(pose, np.ndarray):
            raise ValueError("the pose must be p(x,y,z,a,b,c) or None")
        if joints is None:
            if pose is None:
                raise ValueError("neither a pose nor joints")
            jt = None
        else:
            jt = _numbers(joints, "joints")
        if name is not None and not isinstance(name, str):
            name = str(name)
        return Target(jt, pose, self.frame, self.tool, name,
                      tuple(conf) if isinstance(conf, (list, tuple)) else None)

    def _m_MoveJ(self, a, line, call, kind="J", checked=False):
        name = self.target_name
        self.target_name = None
        target = self._target(a["pose"], a["joints"], a.get("conf_RLF"), name, checked)
        self._add(Move(kind, target, None, line, call))

    def _m_MoveL(self, a, line, call):
        self._m_MoveJ(a, line, call, "L")

    def _m_MoveC(self, a, line, call, checked=False):
        name, via_name = self.target_name, self.target_name_via
        if isinstance(name, (list, tuple)) and len(name) == 2:  # RoboDK before 5.6.9: [via, end]
            via_name, name = name
        self.target_name = self.target_name_via = None
        via = self._target(a["pose1"], a["joints1"], a.get("conf_RLF_1"), via_name, checked)
        end = self._target(a["pose2"], a["joints2"], a.get("conf_RLF_2"), name, checked)
        self._add(Move("C", end, via, line, call))

    def _m_setFrame(self, a, line, call):
        pose = _pose_arg(a["pose"])
        self.frame = pose
        self._add(SetFrame(pose, _int_or_none(a.get("frame_id")), _str_or_none(a.get("frame_name")), line, call))

    def _m_setTool(self, a, line, call):
        pose = _pose_arg(a["pose"])
        self.tool = pose
        self._add(SetTool(pose, _int_or_none(a.get("tool_id")), _str_or_none(a.get("tool_name")), line, call))

    def _m_Pause(self, a, line, call):
        self._add(Pause(_number(a["time_ms"], "time_ms"), line, call))

    def _speed(self, a, line, call):
        value = _number(next(iter(a.values())), "value")
        if value <= 0:
            raise ValueError(f"must be positive, got {value:g}")
        self._add(SetSpeed(SPEED_METHODS[call], value, line, call))

    _m_setSpeed = _m_setAcceleration = _m_setSpeedJoints = _m_setAccelerationJoints = _speed

    def _m_setZoneData(self, a, line, call):
        self._add(SetZone(_number(a["zone_mm"], "zone_mm"), line, call))

    def _m_setDO(self, a, line, call, analog=False):
        self._add(SetOutput(_io_name(a["io_var"]), _io_value(a["io_value"]), analog, line, call))

    def _m_setAO(self, a, line, call):
        self._m_setDO(a, line, call, analog=True)

    def _m_waitDI(self, a, line, call):
        timeout = a.get("timeout_ms", -1)
        timeout = -1.0 if timeout is None else _number(timeout, "timeout_ms")
        self._add(WaitInput(_io_name(a["io_var"]), _io_value(a["io_value"]), timeout, line, call))

    def _m_RunCode(self, a, line, call):
        code = a["code"]
        if not isinstance(code, str):
            raise ValueError("code must be a string")
        if a.get("is_function_call"):
            name, args = call_target(code)
            if not name:
                raise ValueError("the program name is empty")
            self._add(Call(name, args, line, call))
        else:
            self._add(RawCode(code, line, call))

    def _m_RunMessage(self, a, line, call):
        text = str(a["message"])
        self._add(Comment(text, line, call) if a.get("iscomment") else Message(text, line, call))

    def _m_addline(self, a, line, call):
        self._add(RawCode(str(a["newline"]), line, call))

    def _m_addlog(self, a, line, call):
        self._add(Comment(f"log: {a['newline']}", line, call))

    def _finish(self) -> None:
        for sub in self.program.subprograms:
            if not sub.name:
                sub.name = Path(self.file).stem or "Main"
            if not sub.finished and not self.program.incomplete:
                self.program.diagnostics.append(Diagnostic(sub.line, WARNING, f"program {sub.name} has no "
                                                                              f"ProgFinish"))
        if self.post_var is None:
            raise _not_a_program("\n".join(self.lines), self.file)


API_MODULES = ("robolink", "robodk.robolink", "robodk")


def _not_a_program(text: str, file: str) -> UserError:
    """Why a Python file without `r = RobotPost(...)` cannot be read, at the line that shows it."""
    try:
        tree = ast.parse(text, filename=file)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        tree = ast.Module(body=[], type_ignores=[])
    nodes = sorted((n for n in ast.walk(tree) if hasattr(n, "lineno")), key=lambda n: (n.lineno, n.col_offset))
    for node in nodes:
        if isinstance(node, ast.ClassDef) and node.name == "RobotPost":
            return UserError("this is a RoboDK post processor (it defines class RobotPost), not a program: postproc "
                             "converts the programs RoboDK generates with a post (RoboDK's PostProg<Name>.py)",
                             file=file, line=node.lineno, exit_code=EXIT_USAGE)
    for node in nodes:
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
                and _dotted(node.value.func) == "RobotPost" and not isinstance(node.targets[0], ast.Name)):
            return UserError(f"RobotPost(...) is assigned to {shorten(ast.unparse(node.targets[0]), 40)}: postproc reads "
                             "programs that build it as a top-level variable (`r = RobotPost(...)`), as RoboDK "
                             "writes them", file=file, line=node.lineno, exit_code=EXIT_USAGE)
    api = _first_api_call(nodes)
    if api is not None:
        return UserError(f"a RoboDK API program ({api[1]}): it must run to be converted, and postproc does not run "
                         f"a program unless asked. Either run it with `postproc {Path(file).name} --execute` (this "
                         "runs your code, as RoboDK does; give --station station.json for the station's items), or "
                         "open it in RoboDK and generate the program with the RASM_Dofbot5 post "
                         "(postproc/robodk_post/)", file=file, line=api[0], exit_code=EXIT_USAGE)
    return UserError("not a RoboDK program: no `r = RobotPost(...)` line", file=file, line=1, exit_code=EXIT_USAGE)


def _first_api_call(nodes) -> tuple[int, str] | None:
    """(line, what) of the first use of RoboDK's API: a Robolink() call, else its import."""
    for node in nodes:
        if isinstance(node, ast.Call) and (_dotted(node.func) or "").split(".")[-1] == "Robolink":
            return node.lineno, "Robolink()"
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module in ("robolink", "robodk.robolink"):
            return node.lineno, f"from {node.module} import"
        if isinstance(node, ast.Import) and any(a.name in ("robolink", "robodk.robolink") for a in node.names):
            return node.lineno, "import robolink"
    return None


def read_executed(file: str, text: str, calls: list) -> tuple[Program, list]:
    """The Program of a generated file from the calls a run of it made: [(method, args, kwargs, line)], poses
    as numpy arrays. Also returns, per call, the instructions it added (to say where in the run they came from)."""
    reader = _Reader(file, text)
    added = []
    for method, args, kwargs, line in calls:
        before = [(sub, len(sub.instructions)) for sub in reader.program.subprograms]
        reader.executed_call(method, args, kwargs, line)
        new = [ins for sub, n in before for ins in sub.instructions[n:]]
        known = {id(sub) for sub, _ in before}
        new += [ins for sub in reader.program.subprograms if id(sub) not in known for ins in sub.instructions]
        added.append(new)
    reader._finish()
    return reader.program, added


def _try_statements(stmt: ast.Try):
    yield from stmt.body
    for h in stmt.handlers:
        yield from h.body
    yield from stmt.orelse
    yield from stmt.finalbody


def _describe(stmt: ast.stmt) -> str:
    names = {ast.For: "loop", ast.While: "loop", ast.If: "if statement", ast.With: "with statement",
             ast.Try: "try statement", ast.Assign: "assignment", ast.AugAssign: "assignment",
             ast.AnnAssign: "assignment", ast.Delete: "del statement", ast.Global: "global statement",
             ast.Assert: "assert", ast.Expr: "expression", ast.Pass: "pass"}
    return names.get(type(stmt), type(stmt).__name__.lower() + " statement")


def _dotted(node: ast.AST) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


_BINOPS = {ast.Add: float.__add__, ast.Sub: float.__sub__, ast.Mult: float.__mul__, ast.Div: float.__truediv__}


def _literal(node: ast.AST, pose_names: dict):
    """The value of a literal expression: numbers, strings, None, lists, simple arithmetic, poses."""
    if isinstance(node, ast.Constant):
        if isinstance(node.value, (complex, bytes)) or node.value is Ellipsis:
            raise NotLiteral(node, "is not a number or a string")
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _literal(node.operand, pose_names)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise NotLiteral(node, "is not a number")
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a, b = _literal(node.left, pose_names), _literal(node.right, pose_names)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b)):
            raise NotLiteral(node, "is arithmetic on something other than numbers")
        try:
            return _BINOPS[type(node.op)](float(a), float(b))
        except ZeroDivisionError:
            raise NotLiteral(node, "divides by zero") from None
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, pose_names) for e in node.elts]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in pose_names:
        if node.keywords:
            raise NotLiteral(node, "passes keywords to a pose function")
        return _pose(pose_names[node.func.id], [_literal(a, pose_names) for a in node.args], node)
    if isinstance(node, ast.Name):
        raise NotLiteral(node, "is a variable, whose value would have to be run")
    if isinstance(node, ast.Call):
        raise NotLiteral(node, "is a function call, which is not run")
    raise NotLiteral(node)


def _built(value):
    """Values from robodk_lines with its ('pose', kind, args) placeholders built into matrices."""
    if isinstance(value, tuple) and value and value[0] == "pose":
        try:
            return _pose(value[1], [_built(a) for a in value[2]], None)
        except NotLiteral:
            raise ValueError("not a pose") from None
    if isinstance(value, list):
        return [_built(v) if type(v) in (list, tuple) else v for v in value]
    return value


def _pose(kind: str, args: list, node: ast.AST) -> np.ndarray:
    try:
        if kind == "eye":
            return np.eye(4)
        if kind == "Mat":
            m = np.array(args[0], dtype=np.float64) if len(args) == 1 else None
            if m is None or m.shape != (4, 4):
                raise ValueError
            return _checked(m, node)
        if kind == "transl":
            values = args[0] if len(args) == 1 and isinstance(args[0], list) else args
            return _checked(poses.transl(*_numbers(values, "transl", 3)), node)
        if kind == "Pose" and len(args) == 6:  # robomath.Pose(x,y,z,rx,ry,rz): the XYZ convention
            return _checked(poses.pose_xyz(*_numbers(args, "Pose", 6)), node)
        values = args[0] if len(args) == 1 and isinstance(args[0], list) else args
        values = _numbers(values, "pose", 6)
        return _checked(poses.xyzrpw(*values) if kind == "xyzrpw" else poses.posepp(*values), node)
    except (ValueError, TypeError):
        raise NotLiteral(node, "is not a pose of six numbers") from None


def _checked(m: np.ndarray, node) -> np.ndarray:
    if not np.all(np.isfinite(m)):
        raise NotLiteral(node, "holds a number that is not finite")
    return m


def _finite(v) -> bool:
    """math.isfinite, but an integer literal too large for a float (10**400) is not finite either."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _shown(v) -> str:
    return repr(v) if not isinstance(v, int) or abs(v) < 10 ** 30 else "a number too large"


def _numbers(values, what: str, count: int | None = None) -> tuple[float, ...]:
    if not isinstance(values, (list, tuple)):
        raise ValueError(f"{what} must be a list of numbers")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
            raise ValueError(f"{what} must hold finite numbers, got {_shown(v)}")
        out.append(float(v))
    if count is not None and len(out) != count:
        raise ValueError(f"{what} needs {count} numbers, got {len(out)}")
    return tuple(out)


def _number(v, what: str) -> float:
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            raise ValueError(f"{what} must be a number, got {v!r}") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
        raise ValueError(f"{what} must be a finite number, got {_shown(v)}")
    return float(v)


def _pose_arg(v) -> np.ndarray:
    if not isinstance(v, np.ndarray):
        raise ValueError("the pose must be p(x,y,z,a,b,c)")
    return v


def _name(v) -> str:
    if not isinstance(v, str):
        raise ValueError(f"a program name must be a string, got {v!r}")
    return v.strip()


def _int_or_none(v):
    return int(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _str_or_none(v):
    return v if isinstance(v, str) else None


def _io_name(v):
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f"an I/O name must be a number or a string, got {v!r}")
    if isinstance(v, float):
        if not v.is_integer():
            raise ValueError(f"an I/O number must be whole, got {v!r}")
        v = int(v)
    return v


def _io_value(v):
    if isinstance(v, bool):
        return int(v)
    if not isinstance(v, (int, float, str)):
        raise ValueError(f"an I/O value must be a number or a string, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError(f"an I/O value must be finite, got {v!r}")
    return v
