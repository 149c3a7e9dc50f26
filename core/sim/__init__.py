"""Physics verification in MuJoCo (issue 9): convex decomposition, scene, trials.

Nothing here is imported by the default plan: `mujoco` and `coacd` load only when a spec sets
``verify``.
"""
