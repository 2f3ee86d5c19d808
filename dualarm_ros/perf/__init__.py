"""The benchmark a user runs to judge their own machine (``dualarm-bench``) and what it runs.

- :mod:`.bench`: the graph's benchmark (``python -m dualarm_ros.bench``): ticks, period
  error, latency, loss, against the naive baseline and a plain loop alone;
- :mod:`.graph_figures`: one bench run's figures from its files, and the witnesses' stalls;
- :mod:`.naive_baseline`: the same 1 kHz exchange written the obvious rclpy way;
- :mod:`.loop_floor`: a plain deadline loop alone, the floor this machine allows;
- :mod:`.lockstep`: the sim-clock lockstep's start-up and step figures.

The tools that measure this project's own costs on its test machine (ftrace of late ticks,
one bare publisher, the player's and the bridge's timing, the recorder's CPU) are not
installed: ``benchmarks/`` at the top of the checkout.
"""
