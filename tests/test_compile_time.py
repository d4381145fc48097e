"""`predrl.tools.compile_time`: the LLVM share of a compile measured from numba's events, and a
system that cannot be compiled named in one line."""

import time

import numpy as np
import pytest
from numba import njit

from predrl.tools.compile_time import cold, llvm_time


def test_llvm_time_counts_a_compile_and_nothing_after():
    @njit  # not cached: compiled in this process, whatever is on disk
    def horner(c, x):
        acc = 0.0
        for k in range(c.shape[0]):
            acc = acc * x + c[k]
        return acc

    c = np.array([2.0, -3.0, 0.5])
    t0 = time.process_time()
    with llvm_time() as llvm:
        assert horner(c, 1.5) == 2.0 * 1.5 ** 2 - 3.0 * 1.5 + 0.5
    cpu = time.process_time() - t0
    assert 0.0 < llvm[0] <= cpu
    after = llvm[0]

    @njit
    def other(x):
        return x + 1.0

    assert other(1.0) == 2.0  # compiled after the block: not counted
    assert llvm[0] == after


def test_a_system_that_does_not_exist_is_named_in_one_line():
    with pytest.raises(SystemExit) as e:
        cold("no_such_system")
    msg = str(e.value)
    assert msg.startswith("compile_time: compiling no_such_system failed: ")
    assert "\n" not in msg and "no_such_system" in msg.split("failed: ", 1)[1]
