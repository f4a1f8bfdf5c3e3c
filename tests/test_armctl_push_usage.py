"""`armctl push`'s arguments without a robot: only the program and the host are required."""
from __future__ import annotations

import pytest

from runtime.cli import build_parser
from runtime.commands.push import _split_run_args


def test_a_missing_host_names_only_the_host(cmd, tmp_path):
    r = cmd("armctl", "push", tmp_path / "job.rbin")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == ("armctl push: error: the following arguments are required: [USER@]HOST[:PORT] "
                                "(see --help)")


@pytest.mark.parametrize("argv, run_args, run", [
    (["job.rbin", "pi@robot"], [], False),
    (["job.rbin", "pi@robot", "--run", "--", "--loop", "--sim"], ["--loop", "--sim"], True),
    (["job.rbin", "pi@robot", "--", "--loop"], ["--loop"], False),
])
def test_run_args_are_optional_and_follow_the_host(argv, run_args, run):
    args = build_parser().parse_args(["push", *argv])
    assert _split_run_args(args) == run_args and args.run is run and args.target == "pi@robot"
