"""The plant loops a simulation steps (esn_fmu.loops): a kernel's first call said to be
compiling while it runs, and compiled or loaded after."""

from __future__ import annotations

import threading
import time


def test_a_first_call_that_compiles_says_so_while_it_runs_and_after(monkeypatch):
    from types import SimpleNamespace

    from esn_fmu import loops

    said, noticed = [], threading.Event()

    def info(message, *args):
        said.append(message % args)
        if "compiling for this machine" in said[-1]:
            noticed.set()

    monkeypatch.setattr(loops, "compile_logger", SimpleNamespace(info=info, debug=info))
    monkeypatch.setattr(loops, "COMPILE_NOTICE_AFTER", 0.05)

    def call():  # a compile that takes a while
        assert noticed.wait(10), "no notice while compiling"
        kernel.signatures.append("compiled")
        return 42

    kernel = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={"sig": 1}), __name__="fused_block"
    )
    assert loops._timed_first_call(kernel, call) == 42
    assert loops._timed_first_call(kernel, lambda: 7) == 7  # later calls: nothing more to say
    assert said[0].startswith("fused_block: compiling for this machine")
    assert said[1].startswith("fused_block: compiled in") and len(said) == 2

    said.clear()
    quick = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={}), __name__="washout"
    )
    loops._timed_first_call(quick, lambda: None)  # loaded from the cache at once: no notice
    assert len(said) == 1 and "loaded from numba's cache" in said[0]

    said.clear()
    loaded = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={}), __name__="fused_block"
    )

    def long_block():  # loaded from the cache, then a first block that computes for a while
        loaded.signatures.append("loaded")
        time.sleep(0.3)

    loops._timed_first_call(loaded, long_block)
    assert len(said) == 1 and "loaded from numba's cache" in said[0]  # not called a compile
