"""Suite-wide settings: the CLI's persistent compilation cache is off unless a test turns it on.

`coronarybench run` and `bench sim` cache compiled XLA programs in the user's cache directory;
the suite should neither write there nor depend on what an earlier run left in it.
tests/cli/test_bench_cli.py points the cache at a temporary directory to test it.
"""

from __future__ import annotations

import os

os.environ.setdefault("CORONARYBENCH_COMPILE_CACHE", "off")
