import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coronarybench.eval.protocol import _children_environ


def _platforms() -> str | None:
    return os.environ.get("JAX_PLATFORMS")


def test_workers_start_with_cpu_jax_and_the_parent_is_restored(monkeypatch):
    """Processes spawned in the block see JAX_PLATFORMS=cpu; the parent's value comes back."""
    monkeypatch.setenv("JAX_PLATFORMS", "cuda")
    with _children_environ(JAX_PLATFORMS="cpu"), mp.get_context("spawn").Pool(1) as pool:
        assert pool.apply(_platforms) == "cpu"
    assert os.environ["JAX_PLATFORMS"] == "cuda"
    monkeypatch.delenv("JAX_PLATFORMS")
    with _children_environ(JAX_PLATFORMS="cpu"):
        assert os.environ["JAX_PLATFORMS"] == "cpu"
    assert "JAX_PLATFORMS" not in os.environ


_ORPHANS = """
import functools, multiprocessing as mp, os, sys, time
from pathlib import Path
from coronarybench.eval.protocol import _worker_init

if __name__ == "__main__":
    ctx = mp.get_context("spawn")
    hang = functools.partial(time.sleep, 120)  # a long env build
    watched = ctx.Process(target=_worker_init, args=(hang, dict, os.getpid()))
    plain = ctx.Process(target=_worker_init, args=(hang, dict, None))
    watched.start(); plain.start()
    Path(sys.argv[1]).write_text(f"{watched.pid} {plain.pid}")
    time.sleep(1.0)
    os._exit(0)  # a killed run: no pool shutdown, no join
"""


def _alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie waiting for an unreaping init counts as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_run_is_killed(tmp_path):
    """A worker whose parent dies exits on its own (watchdog); one without the watchdog (the
    control) is still there."""
    script = tmp_path / "orphans.py"
    script.write_text(_ORPHANS)
    pids = tmp_path / "pids"
    # Not through pipes: the workers inherit them and would hold them open.
    subprocess.run(
        [sys.executable, str(script), str(pids)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=120,
        check=True,
    )
    watched, plain = (int(x) for x in pids.read_text().split())
    try:
        deadline = time.monotonic() + 20.0
        while _alive(watched) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(watched)
        assert _alive(plain)
    finally:
        for pid in (watched, plain):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
