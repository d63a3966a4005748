"""The application on top of the runtime: the ``alliance`` command line, ``alliance up``, the
benchmarks and the reports. It may import every package; none imports it."""
