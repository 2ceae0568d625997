"""Data: training episodes and demonstration records (datasets.py: formats, builders,
validation), their collection in simulation (collect.py) and the import of real UR16e
recordings (rtde.py)."""
