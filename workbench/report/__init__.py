"""The run report and the notebooks' helpers: loading run folders, one drawing module per stage.

Everything drawn is read from a run folder's files (with `workbench.model`), the scene's
demonstration videos (the few frames shown) and its robot.csv; no stage's work is redone here.
Grading against tolerances and `truth/` lives in `workbench.grading`. marimo is never imported:
the notebook helpers (`workbench.report.notebook`) are handed the `mo` module.
"""
