"""GPGP planner: decentralized planning agents that coordinate by messages only.

Entry point `planner.gpgp.solver.solve(problem, options)`.  Modules: params (tuning
constants), messages (plain-data messages), transport (delivery + log), view (each
agent's subjective view and the shared view rebuilt from messages), rating (the
referee's formulas), assignment (branch and bound), market (allocation S and the
F-improving move search), referee (redundancy decisions), scheduler (local scheduling),
agent (the protocol), solver (the engine), trace (readable message log).  See docs/gpgp.md.
"""
