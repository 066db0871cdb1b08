"""The paper's guidance, pure: laws, fixed-time terms, allocation, limits, the reference
simulator. No sockets, no clocks, no writes (scenarios.py reads a TOML file); imports
nothing else of the project."""
