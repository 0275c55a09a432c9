"""Monte Carlo campaigns and controller-parameter sweeps on Dask.

``pmlm campaign SCENARIO`` draws samples of the uncertain quantities declared in the
scenario's ``[campaign]`` table and runs each one as a co-simulation;
``pmlm sweep SCENARIO --param controller.gamma=0.1,0.3,1,3`` runs a grid over FMU
parameters. Both use the same task (:func:`run_one`: one scenario with ``--set``
style overrides -> one table row) on a local ``dask.distributed`` cluster (W worker
processes, one thread each), an existing scheduler, or in-process (``workers=0``).
The FMUs travel to the workers as bytes (``tasks.FmuBundle``, scattered once and
unpacked once per worker process into its own temp folder), so a cluster needs to
share no files with the client; every task instantiates its own FMUs in the worker,
so no FMU instance crosses a process.

The ``[campaign]`` table (docs/campaigns.md)::

    [campaign]
    samples = 200              # default of --samples
    seed = 1                   # default of --seed
    start = 5.0                # the window each sample simulates (default: [experiment])
    stop = 10.0
    step = 1e-4                # optional: the communication step / algorithm of the samples
    algorithm = "gauss-seidel"
    initial_state = "reference"  # "scenario" (default): y0, y_dot0 as in the file;
                                 # "reference": the reference's y_ref, y_ref_dot at start
    settle = 7.5               # ultimate error = max |e| for t >= settle (default: last 20 %)

    [campaign.vary]            # "INSTANCE.PARAMETER" = one distribution (uniform draws)
    "plant.dm_amp" = { uniform = [-5.0, 5.0] }     # absolute bounds
    "plant.fv" = { percent = 20 }                  # nominal * (1 +- 20 %)
    "plant.y0" = { offset = [-5e-4, 5e-4] }        # nominal + offset
    "disturbance.start_times" = { offset = [-0.5, 0.5] }   # each pulse time on its own

The nominal of a parameter is the scenario's value, else the FMU's default. Samples
are drawn up front in the client with ``numpy.random.default_rng(seed)``, sample by
sample in the table's order: sample i is the same whatever the number of samples or
workers.
"""

from .campaign_files import campaign_summary, rank_correlations
from .runs import parse_grid, run_campaign, run_sweep
from .spec import CampaignSpec, Vary, draw_samples, load_campaign, parse_campaign
from .tasks import RESULT_KEYS, execute, run_one

__all__ = [
    "RESULT_KEYS", "CampaignSpec", "Vary", "campaign_summary", "draw_samples", "execute",
    "load_campaign", "parse_campaign", "parse_grid", "rank_correlations", "run_campaign",
    "run_one", "run_sweep",
]
