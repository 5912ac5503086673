"""Everything that touches a robot or the outside world: the ``Robot`` protocol, the
PyBullet simulator, controllers, skills, tasks, services, visualisation and the CLI.

The only package that imports pybullet, zenoh and rerun.
"""

__all__: list[str] = []
