"""The staged pipeline of ``visnav reproduce`` and ``visnav demo``: trainings, evaluations, statistics,
tables, figures, episode GIFs and a report, each redone only when its inputs change.

Modules: :mod:`~visnav.reproduce.presets` (what runs: the main job and the paper's presets),
:mod:`~visnav.reproduce.pipeline` (the stage runner and its caching rule),
:mod:`~visnav.reproduce.run` (:func:`~visnav.reproduce.run.run_preset`), the jobs
:mod:`~visnav.reproduce.main_job` and :mod:`~visnav.reproduce.paper`, their building blocks
:mod:`~visnav.reproduce.stages` (episodes run through :func:`visnav.eval.runner.evaluate`),
:mod:`~visnav.reproduce.tables`, :mod:`~visnav.reproduce.figures`, :mod:`~visnav.reproduce.gif`,
:mod:`~visnav.reproduce.resources`, :mod:`~visnav.reproduce.report` and
:mod:`~visnav.reproduce.paper_figures` (the paper's numbers). See docs/reproduce.md.
"""
