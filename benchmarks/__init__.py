"""Tools that measure this machine and the project's own costs, run from the checkout.

Not installed with the package (``pip install`` ships :mod:`dualarm_ros.perf`, the
benchmark a user runs to judge their own machine: ``dualarm-bench``). From the top of the
checkout, ``python -m benchmarks.<tool>``:

- :mod:`.bench_publish`: one bare publisher and subscriber, for the QoS depth;
- :mod:`.late_ticks`: the graph under ftrace, each late plant tick traced to its cause (root);
- :mod:`.ftrace`: the kernel's tracer set up and restored for it, and run_all's processes named;
- :mod:`.play_timing`: how late ``bag play`` sends;
- :mod:`.foxglove_client`: a Foxglove client subscribed to every channel, for the bridge's cost;
- :mod:`.foxglove_app`: what Lichtblick and the Foxglove app send on connecting, counted window by window;
- :mod:`.recorder_cpu`: the recorder's CPU (whole process and per thread) on the default graph.
"""
