"""SkyQuery: sensing with aerial drone video.

Flights are aligned to a local metric frame per region, detections become
dataframes, a small DSL turns them into answers, and a router sends the drones
where the answers are least certain.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("skyquery")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0"

__all__ = ["__version__"]
