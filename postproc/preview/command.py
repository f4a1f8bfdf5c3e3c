"""`python -m postproc.preview INPUT [--html FILE] [--port N] [--speed F]`: preview a program.

`postproc` shares the options with `add_arguments(parser, preview_flag=True)`; after converting it builds
the page with `html_page` (written with its other outputs, all or nothing) and serves with `serve_preview`.
`preview_conversion(result, html=..., serve=...)` does both for a postproc.convert result.

INPUT is a RoboDK program or a target list (converted and validated as `postproc` does, failures drawn in
red), a RASM file (.rasm, assembled in memory) or a binary (.rbin). With --html the preview is written to
a file and nothing is served; otherwise a viewer is served on 127.0.0.1 until Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from runtime.cliutil import ArgumentParser, port_number, positive_float, refuse_overlap, run_main, write_output
from runtime.errors import EXIT_USAGE, UserError
from runtime.gc_pause import no_gc

from ..progress import Progress, phase

PROG = "postproc-preview"


def non_negative_float(text: str) -> float:
    """argparse type: a number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be 0 or more, not {text!r}")
    return value


def add_arguments(p: argparse.ArgumentParser, preview_flag: bool = False) -> None:
    """The preview's options: --html, --port, --speed (and --preview, for `postproc`)."""
    if preview_flag:
        p.add_argument("--preview", action="store_true",
                       help="show the trajectory in a browser tab (a viewer on 127.0.0.1) until Ctrl-C")
    p.add_argument("--html", metavar="FILE", help="write the preview as one self-contained HTML file")
    p.add_argument("--port", type=port_number, default=None, help="port of the viewer on 127.0.0.1 (default: a free one)")
    p.add_argument("--speed", type=positive_float, default=1.0, metavar="F",
                   help="play the motion F times as fast as the robot moves (default 1)")
    p.add_argument("--time-limit", type=positive_float, default=None, metavar="S",
                   help="preview only the first S seconds of robot time (default: all of it; a warning says "
                        "what is left out). An endless loop is cut by the interpreter's step budget")
    p.add_argument("--tolerance-mm", type=non_negative_float, default=None, metavar="MM",
                   help="how far the drawn arm and tool path may stray from the exact motion, so that long "
                        "programs stay small (default 0.5, about a pixel; 0 keeps every point). The end of "
                        "every move and every failure are drawn exactly")


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=(
        "Preview a program in a browser: the arm from the robot description moving along the trajectory the "
        "robot will follow (simulated through the interpreter and motion gate), with the tool path, the "
        "targets, and whatever failed validation in red. Serves a viewer on 127.0.0.1 until Ctrl-C, or "
        "writes one offline HTML file with --html."))
    p.add_argument("input", help="RoboDK program (.py), target list (.csv/.json), RASM (.rasm) or binary (.rbin)")
    p.add_argument("--format", choices=("robodk", "csv", "json"), help="input format for postproc inputs")
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def load_input(path: Path, fmt: str | None, model, time_limit_s: float | None = None):
    """(trajectory, markers, failed) for any input the preview takes."""
    from runtime.kinematics import Kinematics
    from runtime.motion.trajectory import simulate
    from runtime.rasm.binary import load_program

    from .conversion import from_conversion
    from .overlay import markers_from_trajectory

    kin = Kinematics(model)
    suffix = path.suffix.lower()
    if suffix in (".rasm", ".rbin") and fmt is None:
        if suffix == ".rbin":
            trajectory = simulate(load_program(path, model), model, time_limit_s=time_limit_s)
        else:
            try:
                text = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise UserError(f"cannot read: {getattr(exc, 'strerror', None) or exc}", file=str(path)) from None
            trajectory = _assembled(text, model, str(path), time_limit_s)
        return trajectory, markers_from_trajectory(trajectory, kin, names=None), []
    from ..convert import convert_file  # converted and validated as the postproc command does

    result = convert_file(path, fmt=fmt)
    preview = from_conversion(result, model, kin, time_limit_s=time_limit_s)
    return preview.trajectory, preview.markers, preview.failed


def _assembled(text: str, model, filename: str, time_limit_s: float | None = None):
    from runtime.motion.trajectory import simulate
    from runtime.rasm.assembler import assemble
    from runtime.rasm.binary import load_program

    program = load_program(assemble(text, model, filename=filename, source_name=filename).to_bytes(), model)
    return simulate(program, model, time_limit_s=time_limit_s)


def preview_conversion(result, html: str | None = None, serve: bool = False, port: int | None = None,
                       speed: float = 1.0, model=None, rasm_name: str | None = None,
                       time_limit_s: float | None = None, tolerance_mm: float | None = None) -> None:
    """`postproc ... --preview` / `--html FILE`: preview a postproc.convert result (failures in red)."""
    from robot_description import load

    from .conversion import from_conversion

    model = model or load()
    preview = from_conversion(result, model, rasm_name=rasm_name, time_limit_s=time_limit_s)
    show(preview.trajectory, preview.markers, preview.failed, html, port, speed, model, serve=serve,
         name=Path(result.program.file).name, tolerance_mm=tolerance_mm)


def html_page(trajectory, markers, failed, path: str, speed: float = 1.0, model=None, name: str | None = None,
              tolerance_mm: float | None = None) -> str:
    """The preview as one HTML file's text, built before anything is written; titled with the program's
    `name` (its file's), else the page's own."""
    from . import html as build_html
    from .animation import DEFAULT_TOLERANCE_MM
    from .visualizer import PreviewError

    tolerance = DEFAULT_TOLERANCE_MM if tolerance_mm is None else tolerance_mm
    try:
        with no_gc():  # the page of a long program: its keyframes and scene, built before one byte is written
            return build_html(trajectory, markers, failed, speed, model, f"Preview: {name or Path(path).stem}",
                              tolerance)
    except PreviewError as exc:
        raise UserError(str(exc), exit_code=EXIT_USAGE) from None


def say_if_cut_short(trajectory, out=None) -> None:
    if not trajectory.finished:
        print(f"preview: the run ends early: {trajectory.outcome}", file=out or sys.stderr)


def html_written(trajectory, markers, failed, path: str, out=None) -> None:
    """The line that says an HTML preview was written and what it shows."""
    red = len(failed) + sum(1 for m in markers if m.failed)
    print(f"preview: wrote {path} ({trajectory.duration_s:.1f} s of motion, "
          f"{len(markers) + len(failed) - red} targets, {red} failures in red)", file=out or sys.stderr)


def serve_preview(trajectory, markers, failed, port: int | None = None, speed: float = 1.0, model=None) -> None:
    """Serve the viewer until Ctrl-C / SIGTERM (a busy port is a one-line error)."""
    from .live import serve as serve_viewer
    from .visualizer import PreviewError

    try:
        serve_viewer(trajectory, markers, failed, port=port, speed_factor=speed, model=model, out=sys.stdout)
    except PreviewError as exc:
        raise UserError(str(exc), exit_code=EXIT_USAGE) from None


def show(trajectory, markers, failed, html: str | None = None, port: int | None = None, speed: float = 1.0,
         model=None, out=None, serve: bool | None = None, name: str | None = None,
         tolerance_mm: float | None = None, progress=None) -> None:
    """Write the HTML file when `html` is given; serve until Ctrl-C / SIGTERM when `serve` is true
    (by default: when no file is asked for)."""
    if serve is None:
        serve = not html
    say_if_cut_short(trajectory, out)
    if html:
        with phase(progress, "drawing the page"):
            page = html_page(trajectory, markers, failed, html, speed, model, name, tolerance_mm)
        write_output(html, page)
        html_written(trajectory, markers, failed, html, out)
    if serve:
        serve_preview(trajectory, markers, failed, port, speed, model)


def run(args) -> int:
    from robot_description import load
    from runtime.rasm.assembler import AssemblyError

    path = Path(args.input)
    if not path.is_file():
        raise UserError("no such file", file=str(path))
    refuse_overlap([path], [("--html", args.html)])
    model = load()
    progress = Progress(PROG)
    try:
        with progress.phase(f"reading and running {path.name}"):
            trajectory, markers, failed = load_input(path, args.format, model, args.time_limit)
    except AssemblyError as exc:  # every error already starts with file:line:col, as `rasm asm` prints them
        print(exc.report, file=sys.stderr)
        return exc.exit_code
    show(trajectory, markers, failed, args.html, args.port, args.speed, model, name=path.name,
         tolerance_mm=args.tolerance_mm, progress=progress)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(PROG, build_parser, argv)

