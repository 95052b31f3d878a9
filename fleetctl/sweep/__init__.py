"""Many simulated flights from one command: ``--set`` overrides of the fleet file
(``settings.py``), the grid of settings x scenarios x starts x seeds (``grid.py``), flying it in
worker processes (``runner.py``) and the per-setting table of the metrics (``aggregate.py``).
"""
