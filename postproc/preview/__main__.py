"""`python -m postproc.preview INPUT [--html FILE] [--port N] [--speed F]` (see postproc.preview.command)."""
from .command import main

raise SystemExit(main())
