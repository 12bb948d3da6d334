"""Developer tools (layer 5): ``taichi-launch bench`` and what it measures with.

* :mod:`taichi_launch.tools.bench` - member-steps per second of the kernel, the numpy
  reference and a one-member loop; compile times; old-vs-new version runs.
* :mod:`taichi_launch.tools.profiling` - microkernels timing each part of the kernel's step.
* :mod:`taichi_launch.tools.roofline` - float64 operations per member-step, the host's peak and
  the fraction reached.

Old paths ``taichi_launch.bench``, ``.profiling``, ``.roofline`` give the same modules
(``taichi_launch.MOVED``).
"""
