"""nbo_casadi: decentralized NBO guidance of UAV teams tracking moving ground targets.

Data flows one way: scenario -> agents -> plan -> world step -> metrics/results.
Every concept of docs/model.md lives in one module named after it:
``scenario``, ``kinematics``, ``targets``, ``sensor``, ``tracker``, ``network``,
``nbo`` (the NBO problem), ``cost_to_go``, ``backup`` and ``separation`` (the minimum
separation: backup circles and their protocol, the NLP's rows), ``search``, ``policies``,
``simulation``, ``metrics``, ``plots``, ``cli``.
"""

__version__ = "0.1.0"
