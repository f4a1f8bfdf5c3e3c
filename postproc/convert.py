"""The whole conversion in one call: read, validate, emit. The command, the RoboDK post and the
benchmark all go through here, so they convert identically."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from runtime.errors import EXIT_USAGE, UserError
from runtime.gc_pause import no_gc
from runtime.kinematics import Kinematics, default

from . import robodk_reader, targets_reader
from .emit import emit
from .progress import phase
from .program import ERROR, NOTE, WARNING, Diagnostic, Program
from .validate import Options, Progress, Validation, validate

FORMATS = ("robodk", "csv", "json")
_ROBODK_HINT = re.compile(r"RobotPost\s*\(|^\s*(import|from)\s+\w", re.M)


SUFFIXES = {".py": "robodk", ".csv": "csv", ".json": "json"}


def detect(text: str, suffix: str = "") -> str:
    """The format of a file by its extension, or by its content when the extension is not one of ours."""
    if suffix.lower() in SUFFIXES:
        return SUFFIXES[suffix.lower()]
    head = text.lstrip("\ufeff \t\r\n")
    if head[:1] in ("[", "{"):
        return "json"
    if _ROBODK_HINT.search(text):
        return "robodk"
    return "csv"


def read(path: str | Path, fmt: str | None = None, execute=None) -> Program:
    """The Program of a file. `execute` (robodk_api.run.ExecuteOptions): run a RoboDK API program to read it."""
    path = Path(path)
    if fmt is None:
        try:
            with open(path, "rb") as fh:
                head = fh.read(1 << 16)
        except OSError as exc:
            raise UserError(f"cannot read: {exc.strerror or exc}", file=str(path), exit_code=EXIT_USAGE) from None
        fmt = detect(head.decode("latin-1"), path.suffix)
    if execute is not None and fmt != "robodk":
        raise UserError(f"--execute runs a RoboDK Python program; this is a {fmt.upper()} target list (convert it "
                        "without --execute)", file=str(path), exit_code=EXIT_USAGE)
    if fmt == "robodk" and execute is not None:
        from .robodk_api.run import execute_file
        return execute_file(path, execute)
    if fmt == "robodk":
        return robodk_reader.read_file(path)
    return targets_reader.read_file(path, fmt)


@dataclass
class Result:
    program: Program
    validation: Validation
    rasm: str

    @property
    def errors(self) -> int:
        return sum(1 for d in self.diagnostics() if d.severity == ERROR)

    @property
    def warnings(self) -> int:
        return sum(1 for d in self.diagnostics() if d.severity == WARNING)

    def diagnostics(self) -> list[Diagnostic]:
        found = list(self.program.diagnostics)
        for stmt in self.program.statements:
            found.extend(stmt.diagnostics)
        for _, ins in self.program.instructions():
            found.extend(_placed(d, self.program.contexts.get(id(ins))) for d in self.validation.of(ins))
        return sorted(found, key=lambda d: (d.line or 0))

    def report(self, output: str | None) -> dict:
        """A status for every source instruction (and every other statement of the file)."""
        lines = self.program.source_lines
        entries = []
        for sub, ins in self.program.instructions():
            where = self.program.contexts.get(id(ins))
            entries.append(_entry(ins.line, lines, ins.call, sub.name, self.validation.status(ins),
                                  [_placed(d, where) for d in self.validation.of(ins)]))
            if where:
                entries[-1]["where"] = where
        for stmt in self.program.statements:
            status = ("error" if any(d.severity == ERROR for d in stmt.diagnostics) else
                      "warning" if any(d.severity == WARNING for d in stmt.diagnostics) else "ignored")
            entries.append(_entry(stmt.line, lines, None, None, status, stmt.diagnostics))
        entries.sort(key=lambda e: e["line"])
        return {
            "input": self.program.file, "format": self.program.kind, "output": output,
            "valid": self.errors == 0, "errors": self.errors, "warnings": self.warnings,
            "robot": self.program.robot_name, "main": (self.program.main_program.name
                                                       if self.program.main_program else None),
            "incomplete": self.program.incomplete,
            "programs": [{"name": s.name, "line": s.line,
                          "moves": sum(1 for i in s.instructions if type(i).__name__ == "Move")}
                         for s in self.program.subprograms],
            "path_samples": self.validation.samples,
            "file_messages": [_message(d) for d in self.program.diagnostics],
            "instructions": entries,
        }


def _placed(d: Diagnostic, where: str | None) -> Diagnostic:
    """A message about an instruction a run made, saying where in the run: (pass 3 of the loop at line 12)."""
    return d if not where else Diagnostic(d.line, d.severity, f"{d.message} ({where})", d.at_mm)


def _message(d: Diagnostic) -> dict:
    out = {"severity": d.severity, "message": d.message}
    if d.line is not None:
        out["line"] = d.line
    if d.at_mm is not None:
        out["at_mm"] = round(d.at_mm, 3)
    return out


def _entry(line, lines, call, program, status, diags) -> dict:
    text = lines[line - 1].strip() if line and 0 < line <= len(lines) else ""
    entry = {"line": line, "source": text[:200], "status": status,
             "messages": [_message(d) for d in diags if d.severity != NOTE or status == "ignored"]}
    if call:
        entry["call"] = call
    if program is not None:
        entry["program"] = program
    return entry


def convert_program(program: Program, kin: Kinematics | None = None, options: Options = Options(),
                    progress: Progress | None = None, source_name: str | None = None) -> Result:
    kin = kin or default()
    with phase(progress, "checking"):
        validation = validate(program, kin, options, progress)
    name = source_name or Path(program.file).name
    with phase(progress, "writing RASM"):
        rasm = emit(program, validation, name, allow_invalid=True)
    return Result(program, validation, rasm)


def convert_file(path: str | Path, fmt: str | None = None, step_mm: float = 1.0, step_deg: float = 1.0,
                 progress: Progress | None = None, allow_invalid: bool = True, execute=None) -> Result:
    with no_gc():
        with phase(progress, f"reading {Path(path).name}"):
            program = read(path, fmt, execute)
        return convert_program(program, options=Options(step_mm=step_mm, step_deg=step_deg), progress=progress)
