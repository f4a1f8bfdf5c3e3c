"""A pause of Python's cyclic garbage collector around work on long programs.

Converting, assembling, simulating and drawing a program of 100 000 moves builds hundreds of thousands of
small objects that live until the work ends. Each time enough have been made, the cyclic collector scans
every object still alive, and with a long program alive that is most of the time spent (1.4 s of the
preview of 100 000 moves). Nothing they make forms cycles to collect, and objects still go when their last
reference does.
"""
from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def no_gc() -> Iterator[None]:
    """Pause the cyclic collector for the block (nested pauses end with the outermost one)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
