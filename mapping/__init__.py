"""Perception: from depth images and point clouds to map facts.

The only package that imports open3d (lazily, through ``mapping._o3d``).
"""

__all__: list[str] = []
