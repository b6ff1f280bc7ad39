"""LiveHPS++: robust, coherent 3D human motion capture from a single LiDAR.

The package is laid out as the pipeline: ``body`` (SMPL-format body model) ->
``motion`` -> ``lidar``/``scene`` -> ``data`` -> ``models`` -> ``train`` -> ``eval`` ->
``capture``/``viz``. Modules appear as they are built.
"""

__version__ = "0.1.0"
