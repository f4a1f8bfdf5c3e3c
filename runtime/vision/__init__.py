"""The camera module: sources, colour detection, the simulated camera and the tracker.

`opencv` is the one module that imports OpenCV (the image operations the others use);
`camera` is the one that opens cameras, video files and images; `detector` finds the
colours listed in `colors.json`; `tracker` keeps an object centred through a `runtime.robot.Motion` and implements `runtime.robot.VisionPort` for TRACK.
"""
