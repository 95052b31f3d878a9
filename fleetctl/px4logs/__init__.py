"""PX4's own flight logs (ULog): where a flight's are kept beside its flight log (``files.py``) and
pulling them off every vehicle through the MAVSDK backend's log-files plugin (``pull.py``:
``fleetctl logs pull``, ``--pull-logs``)."""
