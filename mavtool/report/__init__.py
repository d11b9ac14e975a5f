"""Batch reports (``mavtool report``): many evaluations over many logs and trials, cached, run in
parallel (a local process pool or a Dask cluster), aggregated into tables, HTML, Markdown, JSON
and JUnit with gates (docs/methods.md §21)."""
