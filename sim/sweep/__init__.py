"""`bdq sweep`: many closed-loop runs of `sim.run.run` on Dask, one row each, and a report.

spec.py     the sweep file (TOML): validation and the list of runs it asks for
outcome.py  one run's metrics -> outcome (recovered, recovered_reversed, survived, crashed, error)
engine.py   the runs on a Dask cluster (embedded LocalCluster or --scheduler), results.parquet
report.py   report.md and its figures from results.parquet
cli.py      the `bdq sweep` subcommand
"""
