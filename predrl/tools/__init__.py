"""Measurement and checking tools run by hand or by the Makefile: the per-step benchmark
(`bench`, `bench_casadi`), the whole-paper projection (`projection`), the engine warm-up
(`warmup`), the cost of a cold engine compile (`compile_time`) and the bounds-checked closed
loops of a system (`check`)."""
