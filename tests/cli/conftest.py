"""Shared fixture: call the `coronarybench` CLI in-process and capture its exit code and output."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from coronarybench.cli import main


@pytest.fixture
def cli(capsys) -> Callable[[list[str]], tuple[int, str, str]]:
    """`cli(argv) -> (exit code, stdout, stderr)` of `coronarybench ARGV`."""

    def run(argv: list[str]) -> tuple[int, str, str]:
        with pytest.raises(SystemExit) as exc:
            main(argv)
            raise SystemExit(0)
        out = capsys.readouterr()
        return exc.value.code or 0, out.out, out.err

    return run
