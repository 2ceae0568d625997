"""The study on top of everything: a run directory's layout and configuration (layout.py),
the paper's whole reproduction (reproduce.py) and its report, tables and figures (report.py)."""
