"""The study on top of everything: a run directory's layout and configuration (layout.py),
the datasets' collection in simulation (collect.py), the paper's whole reproduction
(reproduce.py) and its report, tables and figures (report.py)."""
