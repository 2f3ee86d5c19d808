"""What ``python -m dualarm_ros.run_all`` is made of: :mod:`.children` (starting and
stopping the nodes' processes) and :mod:`.monitor` (progress and the run's summary)."""
