"""The Hydra configuration: ``config.yaml`` and one directory per config group.

A package, so that Hydra finds the YAML files of an installed torchladar on its package
search path (``pkg://torchladar.conf``); see :mod:`torchladar.compose`.
"""
