"""Monte Carlo campaigns (issue 16): a study's trials in chunks on Dask, per-trial rows in Parquet, resumable, the
same results whatever the number of workers (``docs/campaigns.md``).

>>> from startrack.campaign import load_spec, run_campaign, summarise_dir
>>> res = run_campaign(load_spec("examples/campaigns/hostile_centroids.toml"), "out")   # doctest: +SKIP
>>> summarise_dir("out").rows                                                            # doctest: +SKIP

Modules: :mod:`.spec` (the TOML spec), :mod:`.seeds` (per-trial seeds), :mod:`.studies` (what a trial is),
:mod:`.scoring` (attitude errors, GROSS, statistics), :mod:`.records` (records <-> Arrow), :mod:`.store` (the output
folder), :mod:`.runner` (chunks on Dask), :mod:`.summary` (table and plots from the Parquet files).
"""

from startrack.campaign.runner import CampaignResult, run_campaign, run_trials
from startrack.campaign.spec import CampaignSpec, load_spec, parse_spec
from startrack.campaign.studies import STUDIES
from startrack.campaign.summary import CampaignSummary, plot_summary, summarise_dir

__all__ = ["STUDIES", "CampaignResult", "CampaignSpec", "CampaignSummary", "load_spec", "parse_spec",
           "plot_summary", "run_campaign", "run_trials", "summarise_dir"]
