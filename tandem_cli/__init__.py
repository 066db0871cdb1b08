"""The `tandem` command line: composes the guidance service (`bridge`), the stand-ins
(`sim_autopilot`) and the studies (`studies`). The only package allowed to import them all."""
