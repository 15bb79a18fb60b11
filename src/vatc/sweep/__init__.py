"""Parameter studies and Monte-Carlo robustness runs on Dask (``vatc sweep``).

- :mod:`.options`: the run options of ``[run]`` (:class:`~.options.RunOptions`) and the
  columns of a result row;
- :mod:`.definition`: a loaded spec as data (``SweepSpec``, ``Axis``, ``Draw``);
- :mod:`.spec`: the sweep spec (TOML): base scenario, axes, random draws, what to run;
- :mod:`.points`: expansion into points, each keyed by a hash of its resolved scenario and run;
- :mod:`.run`: one point -> one result row (what a worker executes);
- :mod:`.results`: the output folder, Parquet parts written as points finish;
- :mod:`.driver`: the Dask driver (LocalCluster on 127.0.0.1, or an existing scheduler);
- :mod:`.report`: heatmaps, histograms and a Markdown table from an output folder.
"""
