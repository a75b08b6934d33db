"""``visnav reproduce``: the paper's experiments on the embedded simulator (trainings, evaluations,
statistics, Tables 2–10, Figs 8–12, episode GIFs and ``report.md``).

Modules: :mod:`~visnav.reproduce.presets` (what runs), :mod:`~visnav.reproduce.stages` (the stages and
:func:`~visnav.reproduce.stages.run_preset`; episodes run through :func:`visnav.eval.runner.evaluate`),
:mod:`~visnav.reproduce.tables`, :mod:`~visnav.reproduce.figures`, :mod:`~visnav.reproduce.gif`,
:mod:`~visnav.reproduce.resources`, :mod:`~visnav.reproduce.report` and
:mod:`~visnav.reproduce.paper_figures` (the paper's numbers). See docs/reproduce.md.
"""
