"""LiveHPS++: robust, coherent 3D human motion capture from a single LiDAR.

The package is laid out as the pipeline, each layer importing only the ones below it
(``tests/test_layers.py`` checks it): shared helpers (``config``, ``rotations``, ``files``,
``preprocess``) -> ``body`` (SMPL-format body model) -> ``motion`` -> ``lidar`` -> ``scene`` ->
``data`` -> ``models`` -> ``viz`` -> ``eval`` -> ``train`` -> ``capture`` -> ``demo`` -> ``cli``.
"""

__version__ = "0.1.0"
