"""The analysis layer (layer 5): host-only work on the result DataFrames of a run or campaign.

* :mod:`taichi_launch.analysis.statistics` - summary statistics, drivers, window edges.
* :mod:`taichi_launch.analysis.plots` - the matplotlib figures (drawn in worker processes).
* :mod:`taichi_launch.analysis.report` - the HTML + Markdown campaign report.
* :mod:`taichi_launch.analysis.uq_report` - the report's UQ sections (Sobol, Morris).
* :mod:`taichi_launch.analysis.compare` - comparison of two campaign folders.
* :mod:`taichi_launch.analysis.export` - column units, CSV/Parquet with units, netCDF export.
* :mod:`taichi_launch.analysis.stability` - static stability (centre of pressure, static
  margin along recorded flights).

Old paths ``taichi_launch.statistics``, ``.plots``, ``.report``, ``.uq_report``, ``.compare``,
``.export``, ``.stability`` give the same modules (``taichi_launch.MOVED``).
"""
