"""What the transfer experiment's stages do, by kind: ``collection``, ``training`` and ``evaluation``.

Each body is a function of the running experiment (``transfer.experiment.Experiment``: its config,
resolved preset, output folder and paths); ``transfer.plan`` says which run, in which order, with
which inputs.
"""
