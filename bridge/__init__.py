"""The guidance service: what flies a real mission (autopilot links, frames, the platform
feed, setpoints, the mission, its recording and report). Imports only `guidance` and
`mavwire`; never the stand-ins, the studies or the command line."""
