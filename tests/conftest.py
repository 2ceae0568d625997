"""Suite-wide: the longest test modules are collected first.

`make test` distributes whole modules (pytest-xdist's --dist loadfile) in collection order
(--no-loadscope-reorder: xdist would otherwise order them by their number of tests, which
puts the few-test pipeline modules, the longest, last, and leaves one core idle through the
tail). With the longest first, the short modules fill in at the end. The list holds the
modules of more than ~40 s (`pytest --durations=0`); the rest keep their order."""

LONGEST_FIRST = (
    "study/test_reproduce.py",
    "study/test_dask_cluster.py",
    "study/test_gain_search_study.py",
    "cli/test_bench.py",
    "study/test_dagger.py",
    "study/test_scaling.py",
    "study/test_sweep.py",
    "study/test_ilc_trials.py",
    "data/test_collect.py",
    "cli/test_simulate_cli.py",
)


def pytest_collection_modifyitems(session, config, items):
    def rank(item):
        path = item.nodeid.split("::", 1)[0].removeprefix("tests/")
        return LONGEST_FIRST.index(path) if path in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)  # stable: a module's tests, and the other modules, keep their order
