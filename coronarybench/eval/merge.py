"""Results files of one agent and task, run in parts (other cases, other machines), as one.

An evaluation split over machines (`coronarybench run --case ...` on each) or finished in
pieces gives several results files. `merge_results` checks that they are parts of one
evaluation (the same agent, dataset, split, task and agent config, targets, trials, seed and
training block; no episode twice) and returns one results document over all their episodes,
with the summary recomputed and `config.derived.merged_from` naming each part with its
versions.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from coronarybench.errors import InputError
from coronarybench.eval.results import load_results, make_results

Key = tuple[str, int, int]
_SAME_TOP = ("agent", "dataset", "split")
_SAME_CONFIG = ("task", "agent")
_SAME_PROTOCOL = ("targets", "trials", "seed")


def _check_part(path: str, doc: dict, first_path: str, first: dict) -> None:
    """InputError naming `path` when `doc` is not a part of the same evaluation as `first`."""
    for key in _SAME_TOP:
        if doc[key] != first[key]:
            raise InputError(path, f"{key} {doc[key]!r} is not {first_path}'s {first[key]!r}")
    for key in _SAME_CONFIG:
        if doc["config"].get(key) != first["config"].get(key):
            raise InputError(path, f"config.{key} differs from {first_path}'s")
    proto, proto0 = doc["config"].get("protocol", {}), first["config"].get("protocol", {})
    for key in _SAME_PROTOCOL:
        if proto.get(key) != proto0.get(key):
            raise InputError(
                path, f"protocol {key} {proto.get(key)!r} is not {first_path}'s {proto0.get(key)!r}"
            )
    if doc.get("training") != first.get("training"):  # a learned agent: the same policy
        raise InputError(path, f"training block differs from {first_path}'s")


def merge_results(paths: Sequence[str | os.PathLike]) -> tuple[dict[str, Any], list[str]]:
    """(merged results document, notes): the episodes of every file at `paths` in one document.

    Notes say what the merged file lacks (episodes of its cases' protocol that no part has).
    """
    if len(paths) < 2:
        raise InputError(str(paths[0]) if paths else "merge", "give two or more results files")
    docs = [(str(p), load_results(p)) for p in paths]
    first_path, first = docs[0]
    seen: dict[Key, str] = {}
    episodes, metrics, cases, parts = [], [], [], []
    for path, doc in docs:
        _check_part(path, doc, first_path, first)
        extra = doc.get("episode_metrics") or [{} for _ in doc["episodes"]]
        if len(extra) != len(doc["episodes"]):
            raise InputError(path, "episode_metrics and episodes differ in length")
        for ep, m in zip(doc["episodes"], extra, strict=True):
            if ep.key in seen:
                raise InputError(path, f"episode {ep.key} is also in {seen[ep.key]}")
            seen[ep.key] = path
            episodes.append(ep)
            metrics.append(m)
            if ep.case not in cases:
                cases.append(ep.case)
        part = {"file": path, "episodes": len(doc["episodes"]), "versions": doc["versions"]}
        if "derived" in doc["config"]:
            part["derived"] = doc["config"]["derived"]
        parts.append(part)
    proto = dict(first["config"].get("protocol", {}), cases=cases)
    config = dict(first["config"], protocol=proto, derived={"merged_from": parts})
    notes = []
    if all(k in proto for k in ("targets", "trials")):
        want = len(cases) * int(proto["targets"]) * int(proto["trials"])
        if len(episodes) < want:
            notes.append(f"{len(episodes)} of the {want} episodes of these cases' protocol")
    rank = {c: i for i, c in enumerate(cases)}
    order = sorted(
        range(len(episodes)), key=lambda i: (rank[episodes[i].case], *episodes[i].key[1:])
    )
    doc = make_results(
        first["agent"],
        first["dataset"],
        first["split"],
        config,
        [episodes[i] for i in order],
        {"episode_metrics": [metrics[i] for i in order]},
        first.get("training"),
    )
    doc["versions"] = first["versions"]  # the first part's; each part's are in merged_from
    return doc, notes
