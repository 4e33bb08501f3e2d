"""A sweep: named variants (dotted overrides of the pipeline's stage configs) x seeds.

Every (variant, seed) is one run, ``out/runs/<variant>/seed_<s>/``: its resolved pipeline config
(``config.yaml``) and ``run.json`` (the stage directories it used, their wall times, the plans
fine-tuning used, and the evaluation JSONs). The stages themselves live under
``out/stages/<stage>/<key>/`` (or under ``stages``, another sweep's, to share them), keyed by a
hash of the stage's config (paths left out) and of the
stages upstream, so a stage whose config is identical is run once and shared: one demonstration
set and one pretraining per seed serve every fine-tuning variant that starts from them.
Re-running skips finished stages and runs, and resumes an interrupted one where it stopped.
A seed sets the seed of every stage (the demonstrations' frame filter, pretraining, aggregation,
fine-tuning); evaluation seeds are the same for every run.

runs (Run, Stage) <- plan (the config and stage keys) <- ledger (results kept in git) <- local
(one stage after the other here) and ray_jobs (the same stages as Ray tasks).
"""

from rl_bridge.sweep.local import run_sweep
from rl_bridge.sweep.plan import SweepConfig, plan_sweep
from rl_bridge.sweep.runs import Run, Stage

__all__ = ["Run", "Stage", "SweepConfig", "plan_sweep", "run_sweep"]
