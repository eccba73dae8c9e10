"""Flying the guidance on a flight-dynamics model (docs/model.md, "Flying on JSBSim").

:mod:`~nbo_casadi.flight.aerosonde` (the aircraft's published data and trim, numpy only),
:mod:`~nbo_casadi.flight.autopilot` (the loops), :mod:`~nbo_casadi.flight.frames` (local and
geodetic positions), :mod:`~nbo_casadi.flight.departures` (a flown step against the separation
protocol's model), :mod:`~nbo_casadi.flight.fdm` (a UAV on JSBSim: ``pip install -e
'.[flight]'``), and ``aircraft/aerosonde`` (the JSBSim model).
"""
