"""``cosim identify``: a plant's nominal model, friction, model structure, first resonance, backlash and encoder,
measured by experiments.

``experiments`` runs them through the master, ``estimators`` turns the records into numbers with
uncertainties, ``gates`` decides which of them are written as measured, ``report`` writes
``identified.toml``/``identified.json`` and the plots, ``procedure`` runs the whole identification; the command is
:mod:`cosim.cli.identify`.
"""
