"""Data: training episodes and demonstration records (datasets.py: formats, builders,
validation), the training target from recordings (target.py) and the import of real UR16e
recordings (rtde.py). Their collection in simulation is the study's (study/collect.py)."""
