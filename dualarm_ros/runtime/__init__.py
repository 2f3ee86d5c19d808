"""What every node of the graph shares, one module per concern.

- :mod:`.loop`: the deadline loop and the one-thread spin over a persistent wait set;
- :mod:`.rcl`: the private rclpy API that loop relies on, with its version check;
- :mod:`.idle`: work (diagnostics, logging, decoding) fitted into the slack between ticks;
- :mod:`.parameters`: ROS parameters generated from the one schema, validated on set;
- :mod:`.diagnostics`: rejected-input counts and the /diagnostics message;
- :mod:`.process`: process set-up (real-time levers, GC, signals, parent death) and main();
- :mod:`.pm_qos`: the kernel's PM QoS request for idle CPUs (``--idle-poll``);
- :mod:`.cdr`: pre-serialized messages for the 1 kHz streams;
- :mod:`.topics`, :mod:`.stamps`: the graph's names and QoS, stamps and ticks;
- :mod:`.messages`: message classes by type name;
- :mod:`.timing`: the per-tick timing files the bench reads.
"""
