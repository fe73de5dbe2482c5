# Benchmarks (Google Benchmark) and their numpy references.
