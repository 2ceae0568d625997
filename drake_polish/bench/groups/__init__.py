"""The benchmark groups of `drake-polish bench --only` (bench.GROUPS), one module each;
bench/runner.py runs them."""
