"""The `coronarybench` command line. Errors on bad input print one line and exit with status 2."""

from __future__ import annotations

import sys

import click

from coronarybench import __version__
from coronarybench.errors import CoronaryBenchError


@click.group()
@click.version_option(__version__, prog_name="coronarybench")
def cli() -> None:
    """Benchmark suite for autonomous coronary guidewire navigation."""


def _register() -> None:
    from coronarybench.cli.bench import bench
    from coronarybench.cli.compare import compare
    from coronarybench.cli.data import data
    from coronarybench.cli.merge import merge
    from coronarybench.cli.report import report
    from coronarybench.cli.run import run
    from coronarybench.cli.scene import scene

    cli.add_command(bench)
    cli.add_command(compare)
    cli.add_command(data)
    cli.add_command(merge)
    cli.add_command(report)
    cli.add_command(run)
    cli.add_command(scene)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: runs the CLI and maps coronarybench errors to exit status 2."""
    _register()
    try:
        cli.main(args=argv, prog_name="coronarybench", standalone_mode=False)
    except CoronaryBenchError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as err:
        err.show()
        sys.exit(err.exit_code)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
