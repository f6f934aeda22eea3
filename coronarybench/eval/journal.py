"""Episode journal: finished episodes appended to a JSONL file so a long evaluation can resume.

The first line holds the run's config; every further line one Episode and its extra metrics.
`coronarybench run --resume` reads it, skips the episodes already there (episodes are seeded by
their (case, target, trial) alone, so the rest come out as in an uninterrupted run), and the
journal is deleted once the final results file is written.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

from coronarybench.errors import InputError
from coronarybench.eval.results import Episode, load_results

Key = tuple[str, int, int]


def read_journal(path: Path) -> tuple[dict[str, Any], dict[Key, tuple[Episode, dict[str, Any]]]]:
    """(header row, {key: (episode, extra metrics)}) of a journal file. A line that does not
    parse (one cut off by an interruption) is skipped: that episode counts as not run."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    try:
        head = json.loads(lines[0]) if lines else {}
    except json.JSONDecodeError:
        head = {}
    done: dict[Key, tuple[Episode, dict[str, Any]]] = {}
    for line in lines[1:]:
        try:
            row = json.loads(line)
            ep = Episode(**row["episode"])
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
        done[ep.key] = (ep, row.get("extra", {}))
    return head if isinstance(head, dict) else {}, done


def read_run(path: str | os.PathLike) -> tuple[dict[str, Any], dict[Key, tuple[Episode, dict]]]:
    """(config, {key: (episode, extra metrics)}) of a results file or of a journal
    (``*.jsonl``: a run cut short, its finished episodes), for scripts that read either."""
    path = Path(path)
    if path.name.endswith(".jsonl"):
        head, done = read_journal(path)
        return head.get("config", head), done
    doc = load_results(path)
    extra = doc.get("episode_metrics") or [{} for _ in doc["episodes"]]
    return doc["config"], {e.key: (e, m) for e, m in zip(doc["episodes"], extra, strict=True)}


class Journal:
    """Append-only JSONL log of finished episodes next to the results file."""

    def __init__(self, path: Path, config: dict[str, Any], resume: bool) -> None:
        self.path = path
        self.done: dict[Key, tuple[Episode, dict[str, Any]]] = {}
        # JSON round trip so the comparison sees what a resumed run reads back.
        config = json.loads(json.dumps(config))
        if resume and path.exists():
            self._load(config)
            self._fh = open(path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())
        else:
            self._fh = open(path, "w", encoding="utf-8")  # noqa: SIM115
            self._write({"config": config})

    def _load(self, config: dict[str, Any]) -> None:
        head, self.done = read_journal(self.path)
        if head.get("config") != config:
            raise InputError(
                self.path, "journal was written with another config; delete it or drop --resume"
            )

    def _write(self, row: dict[str, Any]) -> None:
        self._fh.write(json.dumps(row) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add(self, ep: Episode, extra: dict[str, Any]) -> None:
        self.done[ep.key] = (ep, extra)
        self._write({"episode": asdict(ep), "extra": extra})

    def close(self, delete: bool) -> None:
        self._fh.close()
        if delete:
            self.path.unlink(missing_ok=True)
