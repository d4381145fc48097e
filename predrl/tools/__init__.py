"""Measurement and checking tools run by hand or by the Makefile: the per-step benchmark
(`bench`, `bench_casadi`), the whole-paper projection (`projection`), the engine warm-up
(`warmup`) and the bounds-checked closed loops of a system (`check`)."""
