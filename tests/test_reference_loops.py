"""The engine reproduces the stored reference closed loops bit for bit (tests/reference_loops.py
says how to regenerate them when a change is meant to move the numbers)."""

import json

from tests.reference_loops import CASES, DATA, compute, differences


def test_reference_loops_bit_identical():
    stored = json.loads(DATA.read_text())
    assert set(stored) == set(CASES)
    now = compute()
    assert differences(stored, now) == []
    assert now == stored
