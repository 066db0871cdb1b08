"""The wire both sides speak, owned by neither: MAVLink 2 signing (`signing`), PX4's
parameter encoding (`px4_params`), telemetry plausibility (`plausibility`), the WGS84
point of MAVLink's global fields (`geodetic`), the platform-state record published on
Zenoh (`platform_record`) and the setpoint frame the bridge sends every cycle
(`setpoint_frame`).

The service (`bridge`) and the stand-ins (`sim_autopilot`) both import from here and never
from each other. Imports nothing of the project: only the standard library, numpy, pymavlink.
"""
