"""`python -m postproc.preview INPUT [--html FILE] [--port N] [--speed F]`: preview a program.

`postproc` shares the options with `add_arguments(parser, preview_flag=True)` and, after converting,
calls `preview_conversion(result, html=args.html, serve=args.preview, port=args.port, speed=args.speed)`.

INPUT is a RoboDK program or a target list (converted and validated as `postproc` does, failures drawn in
red), a RASM file (.rasm, assembled in memory) or a binary (.rbin). With --html the preview is written to
a file and nothing is served; otherwise a viewer is served on 127.0.0.1 until Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from runtime.cliutil import ArgumentParser, port_number, positive_float, run_main
from runtime.errors import EXIT_USAGE, UserError

PROG = "postproc-preview"


def add_arguments(p: argparse.ArgumentParser, preview_flag: bool = False) -> None:
    """The preview's options: --html, --port, --speed (and --preview, for `postproc`)."""
    if preview_flag:
        p.add_argument("--preview", action="store_true",
                       help="show the trajectory in a browser tab (a viewer on 127.0.0.1) until Ctrl-C")
    p.add_argument("--html", metavar="FILE", help="write the preview as one self-contained HTML file")
    p.add_argument("--port", type=port_number, default=None, help="port of the viewer on 127.0.0.1 (default: a free one)")
    p.add_argument("--speed", type=positive_float, default=1.0, metavar="F",
                   help="play the motion F times as fast as the robot moves (default 1)")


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


def load_input(path: Path, fmt: str | None, model):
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
            trajectory = simulate(load_program(path, model), model)
        else:
            try:
                text = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise UserError(f"cannot read: {getattr(exc, 'strerror', None) or exc}", file=str(path)) from None
            trajectory = _assembled(text, model, str(path))
        return trajectory, markers_from_trajectory(trajectory, kin, names=None), []
    from ..convert import convert_file  # converted and validated as the postproc command does

    result = convert_file(path, fmt=fmt)
    preview = from_conversion(result, model, kin)
    return preview.trajectory, preview.markers, preview.failed


def _assembled(text: str, model, filename: str):
    from runtime.motion.trajectory import simulate
    from runtime.rasm.assembler import assemble
    from runtime.rasm.binary import load_program

    program = load_program(assemble(text, model, filename=filename, source_name=filename).to_bytes(), model)
    return simulate(program, model)


def preview_conversion(result, html: str | None = None, serve: bool = False, port: int | None = None,
                       speed: float = 1.0, model=None, rasm_name: str | None = None) -> None:
    """`postproc ... --preview` / `--html FILE`: preview a postproc.convert result (failures in red)."""
    from robot_description import load

    from .conversion import from_conversion

    model = model or load()
    preview = from_conversion(result, model, rasm_name=rasm_name)
    show(preview.trajectory, preview.markers, preview.failed, html, port, speed, model, serve=serve)


def show(trajectory, markers, failed, html: str | None = None, port: int | None = None, speed: float = 1.0,
         model=None, out=None, serve: bool | None = None) -> None:
    """Write the HTML file when `html` is given; serve until Ctrl-C / SIGTERM when `serve` is true
    (by default: when no file is asked for)."""
    from . import write_html
    from .live import serve as serve_viewer
    from .visualizer import PreviewError

    out = out or sys.stderr
    if serve is None:
        serve = not html
    if not trajectory.finished:
        print(f"preview: the run ends early: {trajectory.outcome}", file=out)
    try:
        if html:
            try:
                write_html(trajectory, markers, failed, html, speed_factor=speed, model=model)
            except OSError as exc:
                raise UserError(f"cannot write {html}: {exc.strerror or exc}", exit_code=EXIT_USAGE) from None
            red = len(failed) + sum(1 for m in markers if m.failed)
            print(f"preview: wrote {html} ({trajectory.duration_s:.1f} s of motion, "
                  f"{len(markers) + len(failed) - red} targets, {red} failures in red)", file=out)
        if serve:
            serve_viewer(trajectory, markers, failed, port=port, speed_factor=speed, model=model, out=sys.stdout)
    except PreviewError as exc:
        raise UserError(str(exc), exit_code=EXIT_USAGE) from None


def run(args) -> int:
    from robot_description import load

    path = Path(args.input)
    if not path.is_file():
        raise UserError("no such file", file=str(path))
    model = load()
    trajectory, markers, failed = load_input(path, args.format, model)
    show(trajectory, markers, failed, args.html, args.port, args.speed, model)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(PROG, build_parser, argv)

