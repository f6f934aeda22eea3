"""Are the Warp env's "NaN / huge" sim errors MJWarp overflow bits or a non-finite state?

    PYTHONPATH=/tmp/wsite python benchmarks/warp_overflow_probe.py ignore --batch 8 --chunk 4 \
        --schedule control --total 480 --impl warp --set sim_mjx_solver=Newton --cases 8

`keep` runs benchmarks/mjx_stability.py as it is; `ignore` first patches mjx_impl.WarpImpl so
that its overflow bits (contacts or constraint rows lost to a full pool) never count as a sim
error. The same errors in both runs mean the state itself went non-finite or huge (session 25).
"""

from __future__ import annotations

import sys
from pathlib import Path

import coronarybench.sim.mjx_impl as mjx_impl


def ignore_overflow() -> None:
    """Patch WarpImpl: no overflow bit counts as lost contacts."""
    init = mjx_impl.WarpImpl.__init__

    def patched(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._lost = 0

    mjx_impl.WarpImpl.__init__ = patched


def main() -> None:
    mode = sys.argv.pop(1) if len(sys.argv) > 1 else ""
    if mode not in ("keep", "ignore"):
        sys.exit("usage: warp_overflow_probe.py keep|ignore [mjx_stability.py arguments]")
    if mode == "ignore":
        ignore_overflow()
    sys.path.insert(0, str(Path(__file__).parent))
    import mjx_stability

    mjx_stability.main(sys.argv[1:])


if __name__ == "__main__":
    main()
