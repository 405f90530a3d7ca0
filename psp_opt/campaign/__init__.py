"""Robustness campaigns: many randomised trials on Dask, results in Parquet, fragility plots.

``psp sweep CONFIG.toml --out DIR`` and ``psp sweep-report DIR``; the modules:
:mod:`~psp_opt.campaign.config` (the TOML schema), :mod:`~psp_opt.campaign.trials` (trial
draws and seeds), :mod:`~psp_opt.campaign.runner` (one trial), :mod:`~psp_opt.campaign.cluster`
(Dask), :mod:`~psp_opt.campaign.results` (Parquet), :mod:`~psp_opt.campaign.sweep` (the run)
and :mod:`~psp_opt.campaign.report` (fragility curves, heatmap, summary). Dask and pyarrow
come with the ``sweep`` extra and are imported only when a campaign runs.
"""
