"""Campaigns (`flexsim campaign SPEC.toml`, docs/campaigns.md): the cases of a plan flown on a
pool of local processes or a Dask cluster, one row per case kept as it ends, then the summary and
the figures. One job a module: case.py flies one case and measures it, results.py keeps the rows
and histories on disk, pool.py runs cases on local processes or Dask, run.py the campaign
(resume, Ctrl-C, progress), report.py the Markdown summary and the PNG figures."""
