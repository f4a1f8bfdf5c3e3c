"""`armctl detect IMAGE [--json] [--annotate OUT.png]`: the colour objects the camera module finds."""
from __future__ import annotations

import json
from pathlib import Path

from ..cliutil import ArgumentParser, refuse_overlap, write_output
from ..errors import UserError


def register(sub) -> None:
    p: ArgumentParser = sub.add_parser(
        "detect", help="find the red, green and blue objects in an image",
        description="The largest object of each colour in an image (colours and HSV ranges from the colour "
                    "file): its box (x, y, w, h), centre and area in pixels.")
    p.add_argument("image", metavar="IMAGE", help="image file (PNG, JPEG, ...)")
    p.add_argument("--json", action="store_true", help='print {"objects": [...]} as one JSON object')
    p.add_argument("--annotate", metavar="OUT", help="also write the image with boxes drawn (PNG, JPEG, ...)")
    p.add_argument("--colors", metavar="FILE", help="colour file to use (default: the bundled colors.json)")
    p.add_argument("--color", action="append", metavar="NAME", help="only this colour (repeatable)")
    p.add_argument("--process-width", type=int, metavar="PX",
                   help="shrink wider images to this width first (0: full resolution; default from the colour file)")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    try:
        from ..vision import colors
        from ..vision.camera import check_image_suffix, encode_image, read_image
        from ..vision.detector import Detector, annotate
    except ImportError as exc:
        raise UserError(f"armctl detect needs OpenCV ({exc.name} is missing): pip install 'rasm-arm[pi]'") from None

    table = colors.load(args.colors)
    if args.process_width is not None:
        if args.process_width < 0:
            raise UserError(f"--process-width must be 0 or more, not {args.process_width}")
        table = replace(table, settings=replace(table.settings, process_width=args.process_width))
    names = args.color or None
    if names:
        for n in names:
            table.get(n)
    refuse_overlap([args.image, args.colors], [("--annotate", args.annotate)])
    if args.annotate:
        out = Path(args.annotate)
        check_image_suffix(out)  # refuse an unknown output type before doing any work
    frame = read_image(args.image)
    detector = Detector(table)
    found = detector.detect(frame, names)
    if args.annotate:
        data = encode_image(annotate(frame, found, table), out.suffix)
        write_output(out, data)
    if args.json:
        print(json.dumps({"objects": [d.as_dict() for d in found]}))
    else:
        if not found:
            print("no objects found")
        for d in found:
            x, y, w, h = d.box
            cx, cy = d.center
            print(f"{d.color:<6} box x={x} y={y} w={w} h={h}  center=({cx:.1f}, {cy:.1f})  area={d.area}")
    return 0

