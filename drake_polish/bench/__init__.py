"""The benchmarks, importable: runner.py collects them into `drake-polish bench`'s results
(bench.json); each other module measures one part and also runs on its own
(`python -m drake_polish.bench.<name> --help`)."""

# The benchmark groups of `drake-polish bench --only`, here so that the command line builds
# its parser without importing runner.py (which imports torch and pydrake, ~1.5 s).
GROUPS = ("plant", "closed_loop", "removal", "dmp", "training", "inference", "collect")
