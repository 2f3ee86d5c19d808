"""Generated documentation: the ROS params files in ``config/ros/`` and the pages in ``msg_docs/``.

``python -m dualarm_ros.docgen [--check] [--capture]`` writes them from the one parameter
schema (:mod:`dualarm_sim.params.scenario`) and the topic table (:mod:`.topics`); ``--check``
only reports what is out of date (a test runs it).
"""
