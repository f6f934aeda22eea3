"""`coronarybench merge PART.json... --out RESULTS.json`: parts of one evaluation as one file."""

from __future__ import annotations

import click


@click.command("merge")
@click.argument("parts", nargs=-1, required=True, metavar="PART.json...")
@click.option("--out", required=True, metavar="RESULTS.json", help="Merged file (atomic).")
def merge(parts: tuple[str, ...], out: str) -> None:
    """One results file from PARTS of one evaluation (other cases or machines): the same
    agent, dataset, split, configs, targets, trials and seed, and no episode twice."""
    from coronarybench.eval.merge import merge_results
    from coronarybench.eval.report import leaderboard
    from coronarybench.eval.results import write_json_atomic

    doc, notes = merge_results(parts)
    for note in notes:
        click.echo(f"note: {note}", err=True)
    path = write_json_atomic(out, doc)
    click.echo(leaderboard([str(path)], None, False), nl=False)
    click.echo(f"merged {len(parts)} files, {len(doc['episodes'])} episodes: {path}", err=True)
