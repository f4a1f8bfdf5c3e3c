"""`postproc INPUT -o job.rasm`: a RoboDK program or a target list -> validated RASM.

Exit codes: 0 everything valid; 1 a target or path fails (nothing written unless --allow-invalid);
2 unreadable input or bad arguments. Messages are `file:line: severity: message` on stderr.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Sequence

from runtime.cliutil import ArgumentParser, positive_float, run_main, write_atomic
from runtime.errors import EXIT_INVALID, EXIT_USAGE, UserError

from . import convert

MAX_PRINTED = 50  # per severity; the report has them all


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="postproc", description=(
        "Convert a RoboDK program (the Python file RoboDK generates; it is read, never run) or a CSV/JSON "
        "target list to RASM, checking every target and path against the arm: joint limits, reach, "
        "orientation, IK branch jumps, singularities and the table plane."))
    p.add_argument("input", help="RoboDK program (.py), or a target list (.csv, .json)")
    p.add_argument("-o", "--output", help="RASM file to write (default: INPUT with .rasm)")
    p.add_argument("--format", choices=convert.FORMATS, help="input format (default: detected from the content)")
    p.add_argument("--report", metavar="FILE.json", help="write a status for every source instruction")
    p.add_argument("--allow-invalid", action="store_true",
                   help="write the RASM even when checks fail (it is marked INVALID); the exit code is still 1")
    p.add_argument("--step-mm", type=positive_float, default=1.0, help="path sampling step along MoveL/MoveC (mm)")
    p.add_argument("--step-deg", type=positive_float, default=1.0, help="path sampling step in orientation (deg)")
    p.add_argument("-q", "--quiet", action="store_true", help="print errors only")
    from .preview.command import add_arguments as add_preview_arguments
    add_preview_arguments(p, preview_flag=True)
    p.set_defaults(func=run)
    return p




class _Progress:
    """One updating line on a terminal for long programs; silent otherwise."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.last = 0.0
        self.shown = False

    def __call__(self, phase: str, done: int, total: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self.last < 0.2 and done < total):
            return
        self.last = now
        self.shown = True
        sys.stderr.write(f"\rpostproc: checking {phase}: {done}/{total} moves ({100 * done // max(total, 1)}%)")
        sys.stderr.flush()

    def clear(self) -> None:
        if self.shown:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def run(args) -> int:
    source = Path(args.input)
    output = Path(args.output) if args.output else source.with_suffix(".rasm")
    if output.resolve() == source.resolve():
        raise UserError("the output would overwrite the input; give -o", exit_code=EXIT_USAGE)
    if not output.parent.exists() and str(output.parent) not in ("", "."):
        raise UserError(f"cannot write {output}: no directory {output.parent}", exit_code=EXIT_USAGE)
    progress = _Progress(sys.stderr.isatty())
    try:
        result = convert.convert_file(source, fmt=args.format, step_mm=args.step_mm, step_deg=args.step_deg,
                                      progress=progress, allow_invalid=True)
    finally:
        progress.clear()
    _print_diagnostics(result, args.quiet)
    written = False
    if result.errors == 0 or args.allow_invalid:
        _write(output, result.rasm)
        written = True
    if args.report:
        _write(Path(args.report), json.dumps(result.report(str(output) if written else None), indent=1) + "\n")
    summary = (f"{result.program.move_count()} moves in {len(result.program.subprograms)} program(s), "
               f"{result.errors} error(s), {result.warnings} warning(s)")
    if written:
        mark = " (marked INVALID)" if result.errors else ""
        if not args.quiet or result.errors:
            print(f"postproc: wrote {output}{mark}: {summary}", file=sys.stderr)
    else:
        print(f"postproc: {summary}; nothing written (fix the errors, or use --allow-invalid)", file=sys.stderr)
    if args.preview or args.html:  # failures are drawn in red, so preview even an invalid program
        from .preview.command import preview_conversion
        preview_conversion(result, html=args.html, serve=args.preview, port=args.port, speed=args.speed,
                           rasm_name=str(output))
    return EXIT_INVALID if result.errors else 0


def _write(path: Path, text: str) -> None:
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}", exit_code=EXIT_USAGE) from None


def _print_diagnostics(result, quiet: bool) -> None:
    shown = {"error": 0, "warning": 0}
    hidden = {"error": 0, "warning": 0}
    for d in result.diagnostics():
        if d.severity not in shown or (quiet and d.severity != "error"):
            continue
        if shown[d.severity] >= MAX_PRINTED:
            hidden[d.severity] += 1
            continue
        shown[d.severity] += 1
        print(d.format(result.program.file), file=sys.stderr)
    for severity, n in hidden.items():
        if n:
            print(f"postproc: ... and {n} more {severity}s (see --report)", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("postproc", build_parser, argv)


if __name__ == "__main__":
    raise SystemExit(main())
