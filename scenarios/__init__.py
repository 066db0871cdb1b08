"""The scenario and Monte Carlo files shipped with tandem-lift (package data, no code).

Installed as the package `tandem_scenarios` (pyproject.toml maps it to this folder), so the
files travel in a wheel; `guidance.shipped` finds them by name, `tandem scenarios` lists
them and copies one out as a starting point for your own.
"""
