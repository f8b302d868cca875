"""Many bags at once: ``tire-start fleet diagnose|replay|summary`` on Dask distributed.

Rank 5 of the layer order (beside ``testing`` and ``node``): it uses ``analysis``, ``runtime``,
``bags`` and ``config``; the CLI (rank 6) calls it.

- :mod:`.discover`: the BAGS arguments to bag paths, their content hash and metadata.
- :mod:`.jobs`: what a worker does for one bag (the same functions ``tire-start diagnose`` and
  ``tire-start replay`` call), returning plain dicts.
- :mod:`.engine`: the Dask cluster (a ``LocalCluster`` or ``--address``), submitting and collecting.
- :mod:`.store`: the results store, DuckDB written by the client only, plus Parquet exports.
- :mod:`.summary`: the tables of ``fleet summary``.
- :mod:`.run`: the three commands, tying these together.
"""
