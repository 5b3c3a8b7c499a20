"""Research harness around the smear core: I/O, CLI, benchmarks, rendering, metrics."""
