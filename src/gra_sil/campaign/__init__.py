"""Campaigns: many runs of the bench on Dask, from one laptop to a cluster.

A campaign spec (YAML, :mod:`gra_sil.campaign.spec`) names a base scenario, the controllers and
the axes to vary; it expands into runs, each a scenario and a controller.  :mod:`.engine`
sends them to a Dask cluster (a ``LocalCluster`` of worker processes by default, or an existing
scheduler), :mod:`.task` is what a worker does with one run, :mod:`.results` keeps
``results.parquet`` consistent at every moment, and :mod:`.report` writes the envelopes,
exceedance probabilities, the FTC/SOF comparison and the worst runs.
"""

from gra_sil.campaign.spec import Campaign, RunSpec, SpecError, load_spec, parse_spec

__all__ = ["Campaign", "RunSpec", "SpecError", "load_spec", "parse_spec"]
