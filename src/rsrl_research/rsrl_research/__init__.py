"""rsrl_research: the paper's experiments in-process (no rclpy).

engine.py   the batched train/test engine: one batch of the algorithm core per (env, algorithm)
group_spec.py  a group (GroupSpec), its seeds, its agents and training env
checkpoints.py resume state: env state, atomic files, Checkpointer
progress.py    the sweep's progress output
presets.py  the protocols as data (the authors' `paper` protocol, `quick`, ...)
claims.py   tidy tables, learning-rate selection and the claims report with bootstrap CIs
figures.py  the paper's figure types (tt, ll, bb) as PNG
sweep.py    the `rsrl sweep` command
"""
