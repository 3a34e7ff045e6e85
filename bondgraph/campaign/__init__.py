"""Monte-Carlo campaigns: many simulated runs of one model, their table and statistics.

A campaign is a list of :class:`RunSpec` (what one run draws: its noise seed, the true
parameter values, the injected fault), a worker that turns one spec into one row of plain
values (alarms, first alarm time, isolation, estimate), and the :class:`CampaignTable` of the
rows.  :func:`draw_runs` builds the specs from one seed: every :class:`Uncertain` parameter
of the model drawn uniformly inside its interval or at a random corner of the box, faults
of chosen families with swept magnitudes and onset times drawn in a window.
:func:`run_campaign` runs the specs in parallel over local processes, or on a Dask cluster
given its scheduler address, with a progress bar on stderr.  :meth:`CampaignTable.statistics`
gives the false-alarm rate on the healthy runs, the missed-detection rate and the detection
delays per fault family and magnitude, the minimum detectable magnitude, isolation and
estimation accuracy, with exact (Clopper-Pearson) 95 % intervals on the rates.

The package knows nothing of a particular model: the worker does.  A worker is a picklable
top-level callable ``worker(spec) -> dict``; it should build its compiled model once per
process (a module-level cache) and may use :func:`alarm_summary` for the alarm columns.

The package's modules, one concept each: :mod:`~bondgraph.campaign.draws` (what the runs
draw), :mod:`~bondgraph.campaign.alarms` (the alarm columns a worker reports),
:mod:`~bondgraph.campaign.runner` (processes, Dask, the progress bar),
:mod:`~bondgraph.campaign.table` (the table and its files), :mod:`~bondgraph.campaign.stats`
(rates, intervals, delays, minimum detectable magnitude) and
:mod:`~bondgraph.campaign.plots` (the figures).

Examples
--------
>>> from bondgraph import Uncertain
>>> fam = FaultFamily("bias", "sensor", "i", 0.6)
>>> specs = draw_runs({"Ra": Uncertain(8.13, 0.5), "N": 30.0}, healthy=2, faulty=2,
...                   families=[fam], magnitudes=[0.5, 1.0], onset=(1.0, 2.0), seed=1)
>>> [(s.index, s.fault.relative if s.fault else None) for s in specs]
[(0, None), (1, None), (2, 0.5), (3, 1.0)]
>>> all(7.63 <= s.params["Ra"] <= 8.63 for s in specs)
True
>>> worker = lambda s: {"false_alarm": False, "detected": s.fault is not None}
>>> table = run_campaign(specs, worker, workers=1, progress=False)
>>> table.statistics()["healthy"]["false_alarm_rate"]
0.0
"""

from bondgraph.campaign.alarms import alarm_summary
from bondgraph.campaign.draws import FaultFamily, FaultSpec, RunSpec, draw_runs
from bondgraph.campaign.plots import (
    plot_delay_histograms,
    plot_detection_probability,
    plot_estimation_error,
    save_figures,
)
from bondgraph.campaign.runner import Progress, run_campaign
from bondgraph.campaign.stats import (
    DETECTION_LEVEL,
    campaign_statistics,
    clopper_pearson,
    minimum_detectable,
)
from bondgraph.campaign.table import CampaignTable

__all__ = [
    "DETECTION_LEVEL",
    "CampaignTable",
    "FaultFamily",
    "FaultSpec",
    "Progress",
    "RunSpec",
    "alarm_summary",
    "campaign_statistics",
    "clopper_pearson",
    "draw_runs",
    "minimum_detectable",
    "plot_delay_histograms",
    "plot_detection_probability",
    "plot_estimation_error",
    "run_campaign",
    "save_figures",
]
