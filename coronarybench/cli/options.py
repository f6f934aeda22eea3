"""Parsing and checks shared by the CLI commands and the benchmark scripts: --set overrides,
the output folder, file-name slugs."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from coronarybench.errors import InputError


def check_out_dir(out: str) -> Path:
    """The output folder, created if needed; InputError if it cannot be written."""
    path = Path(out).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path, prefix=".write-test-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise InputError(path, f"output folder is not writable ({err.strerror or err})") from None
    return path


def parse_value(value: str) -> int | float | bool | str | None:
    """A --set value as int, float, bool, None ("none") or text."""
    for cast in (int, float):
        try:
            return cast(value)
        except ValueError:
            continue
    return {"true": True, "false": False, "none": None}.get(value.lower(), value)


def parse_overrides(pairs: tuple[str, ...]) -> dict:
    """--set key=value pairs as config overrides (values parsed by `parse_value`)."""
    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise InputError(pair, "--set takes key=value")
        key, value = pair.split("=", 1)
        out[key] = parse_value(value)
    return out


def slug(text: str) -> str:
    """`text` as a file-name part (letters, digits, '_', '.', '-')."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "dataset"
