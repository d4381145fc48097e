"""The engine reproduces the stored reference closed loops bit for bit on a machine that has
them stored; on another machine their early rows agree with every stored machine's
(tests/reference_loops.py says why the last bits depend on the machine and how to regenerate)."""

from tests.reference_loops import (
    CASES,
    EARLY_ROW,
    compute,
    differences,
    early_differences,
    load,
    machine_key,
)


def test_reference_loops_bit_identical():
    machines = load()
    assert machines, "no stored reference loops"
    for entry in machines.values():
        assert set(entry["cases"]) == set(CASES)
    now = compute()
    key = machine_key()
    if key in machines:
        assert differences(machines[key]["cases"], now) == []
    else:
        with_early = {k: m for k, m in machines.items()
                      if all("early_row" in c for c in m["cases"].values())}
        assert with_early, (f"no reference loops for {key} and none stored with row {EARLY_ROW}:"
                            " run `python -m tests.reference_loops` on main's engine")
        for k, m in with_early.items():
            assert early_differences(m["cases"], now) == [], f"against {k}"


def test_the_comparison_sees_one_changed_bit():
    case = next(iter(CASES))
    entry = next(iter(load().values()))["cases"][case]
    changed = dict(entry, total_cost=float.hex(float.fromhex(entry["total_cost"]) * (1 + 2**-52)))
    assert differences({case: entry}, {case: entry}) == []
    assert len(differences({case: entry}, {case: changed})) == 1
