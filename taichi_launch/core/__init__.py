"""The system layer (layer 2): the validated plain-data input of both backends and the
backend-neutral declarations, below the backends and above the models.

* :mod:`taichi_launch.core.setup` - ``Members``, ``Options``, ``EarthModel``, ``Site``,
  ``Setup``: what a backend runs.
* :mod:`taichi_launch.core.system` - the static ``System``, the declarations (state variables,
  outputs, environment record, quantities, history columns, runtime constants), ``State``,
  ``build_system``, ``initial_state``, ``finalize``.
* :mod:`taichi_launch.core.options` - the one option schema (campaign keys, ``make_setup``
  keywords, CLI flags, docs/options.md).

Old paths ``taichi_launch.setup``, ``taichi_launch.system``, ``taichi_launch.options`` give the
same modules (``taichi_launch.MOVED``).
"""
