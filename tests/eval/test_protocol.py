import multiprocessing as mp
import os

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
