"""Scenario files and the runner for closed-loop night pursuit runs.

* :mod:`scenarios.schema`: the YAML schema, :func:`~scenarios.schema.load_scenario`,
  :func:`~scenarios.schema.list_scenarios` and the built-in files ``scenarios/*.yaml``.
* :mod:`scenarios.runner`: ``adtrack run`` and ``adtrack scenarios``.
* :mod:`scenarios.records`: per-frame records and ``frames.csv`` rows.
* :mod:`scenarios.metrics`: the run metrics of ``metrics.json``.
* :mod:`scenarios.video`: run videos with overlays.

The sub-modules are imported on use: :mod:`scenarios.schema` loads the simulator
(PyBullet), which the command line only needs for ``run`` and ``scenarios``.
"""

#: Name of the default scenario (what ``adtrack run`` runs without arguments).
DEFAULT_SCENARIO = "urban_night_car"
