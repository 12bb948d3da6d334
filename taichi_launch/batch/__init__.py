"""The campaign layer (layer 5): a campaign (a batch of simulations, Monte Carlo or sensitivity)
from its TOML file to its result folder.

* :mod:`taichi_launch.batch.config` - campaign files: load, validate, ``--set`` overrides, draw
  the members (``load_campaign``, ``Campaign``).
* :mod:`taichi_launch.batch.run` - running, resuming, replaying and reporting a campaign folder
  (chunks, manifest, executors).
* :mod:`taichi_launch.batch.storage` - the result folder's lock, durable atomic writes,
  checksums, one-line I/O errors.
* :mod:`taichi_launch.batch.limits` - sanity limits checked before a run (time step, memory).
* :mod:`taichi_launch.batch.uq` - the UQ distributions and designs beyond plain Monte Carlo
  (Latin hypercube, Sobol', Saltelli, Morris) and their estimators.

Named ``batch``, not ``campaign``: the old module path ``taichi_launch.campaign`` still means
the run module (``taichi_launch.MOVED``), and ``taichi_launch.campaigns`` is the shipped
campaign files. Old paths ``taichi_launch.campaign_config``, ``.campaign``, ``.storage``,
``.limits``, ``.uq`` give the same modules.
"""
