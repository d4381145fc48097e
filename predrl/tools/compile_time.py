"""`python -m predrl.tools.compile_time [system ...]`: what a cold compile of each system's
engine costs. Each system is compiled in a subprocess of its own with an empty numba cache
folder (a temporary `PREDRL_NUMBA_CACHE`, removed after), by the warm-up's closed loops of every
agent and solver (`predrl.tools.warmup.warm`); one line per system: the subprocess's CPU time,
and the part of it numba spent holding LLVM's lock (its `numba:llvm_lock` events: LLVM's
optimisation and machine code; the rest is numba typing and lowering the engine's functions).
A system is a conf/system/ name or `example` (docs/benchmark.md, "Compile time").

    python -m predrl.tools.compile_time              # endi
    python -m predrl.tools.compile_time endi pendulum example
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def llvm_time():
    """Yields a one-item list that holds, on exit, the process CPU seconds spent inside numba's
    `numba:llvm_lock` events meanwhile."""
    from numba.core import event

    total, started = [0.0], []

    class Listener(event.Listener):
        def on_start(self, ev):
            started.append(time.process_time())

        def on_end(self, ev):
            total[0] += time.process_time() - started.pop()

    listener = Listener()
    event.register("numba:llvm_lock", listener)
    try:
        yield total
    finally:
        event.unregister("numba:llvm_lock", listener)


def measure(system: str) -> dict:
    """In this process (whose numba cache should be empty): compile `system`'s engine."""
    t0 = time.process_time()
    w0 = time.perf_counter()
    from predrl.tools.warmup import warm

    with llvm_time() as llvm:
        warm(system)
    return {"system": system, "cpu_s": time.process_time() - t0,
            "wall_s": time.perf_counter() - w0, "llvm_s": llvm[0]}


def cold(system: str) -> dict:
    """`measure(system)` in a subprocess with a fresh numba cache folder."""
    from predrl.engine.fingerprint import CACHE_ENV

    tmp = tempfile.mkdtemp(prefix="predrl-compile-time-")
    env = dict(os.environ, **{CACHE_ENV: tmp})
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    try:
        proc = subprocess.run([sys.executable, "-m", "predrl.tools.compile_time", "--child",
                               system], env=env, capture_output=True, text=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"compile_time: compiling {system} failed: {last}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m predrl.tools.compile_time",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("systems", nargs="*", default=["endi"], metavar="system",
                    help="conf/system/ names or example (default: endi)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(measure(a.systems[0])), flush=True)
        return 0
    for s in a.systems:
        r = cold(s)
        print(f"{s}: cold compile {r['cpu_s']:.1f} s CPU ({r['wall_s']:.1f} s wall), of it "
              f"{r['llvm_s']:.1f} s in LLVM", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
