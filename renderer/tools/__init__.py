"""Tools that measure: the benchmark, the convergence study, throughput ceilings, diagnostics."""
