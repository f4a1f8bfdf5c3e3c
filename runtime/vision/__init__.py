"""The camera module: sources, colour detection, the simulated camera and the tracker.

`camera` is the one module that opens cameras, video files and images through OpenCV;
`detector` finds the colours listed in `colors.json`; `tracker` keeps an object centred
through a `runtime.robot.Motion` and implements `runtime.robot.VisionPort` for TRACK.
"""
