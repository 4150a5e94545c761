"""Stand-in for the few torchvision names the SRCP authors' agents import.

The torchvision wheel that matches torch 2.13.0 on PyPI needs CUDA libraries; the authors'
agents only use ``utils.make_grid`` / ``utils.save_image`` for debug images (every 10,000
steps) and name ``transforms`` at import. Nothing here is called by the twin harness.
"""

from . import transforms, utils

__all__ = ["transforms", "utils"]
__version__ = "0.0.twin-stub"
