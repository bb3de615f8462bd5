"""Tuning sweeps and fleet replay, from one machine to a Dask cluster.

- :mod:`smo_can.tuning.grid`: ``--grid TABLE.KEY=V1,V2`` axes, combinations, tuned TOML
- :mod:`smo_can.tuning.tasks`: drives as shipped to workers, the scoring task
- :mod:`smo_can.tuning.engine`: this process, a local Dask cluster, or any Dask cluster
- :mod:`smo_can.tuning.sweep`: a sweep prepared on the client and run on an engine
- :mod:`smo_can.tuning.results`: the results rows, ranking and CSV
- :mod:`smo_can.tuning.fleet`: CAN logs replayed on a cluster (``replay --scheduler``)

Dask is imported only by :class:`smo_can.tuning.engine.DaskEngine` (``smo-can[cluster]``).
"""
