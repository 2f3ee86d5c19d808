"""The project's bundled configuration, installed as the package ``dualarm_config``.

``scenarios/<name>.yaml`` are the scenarios a user edits (the library's YAML layout);
``ros/<name>.yaml`` are the ROS 2 params files generated from them by
``python -m dualarm_ros.docgen``. Nothing here is code: the library finds these files
with :mod:`importlib.resources` (:func:`dualarm_sim.params.scenario.config_dir`), so that they
are found wherever the project is installed.
"""
