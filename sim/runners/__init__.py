"""The scenario runners: every vehicle of a scenario in one process.

- :class:`Runner` (``runner.py``): the document's formations, the law and the physics composed in
  one compiled loop per chunk of periods (through :mod:`.batch`), or one period at a time;
  :class:`PlantRunner`: every vehicle's flight software on a plant of its own (a foreign engine);
- :class:`AttitudeRunner` (``sync_runner.py``): Chapter 3's rigid bodies;
- :class:`BatchRunner` (``batch.py``): large formations in one compiled pass, made by
  :func:`generate` (``generate.py``);
- ``engine.py``, ``spacecraft.py``: their compiled kernels; ``common.py``: what they share;
  ``outputs.py``, ``plots.py``: a run's files.
"""

from .batch import BatchRunner
from .common import TRAJ_COLUMNS, RunResult, ScenarioRefused
from .generate import generate, load_batch
from .outputs import write_outputs
from .runner import PLANTS, PlantRunner, Runner, make_plant
from .sync_runner import AttitudeRunner

__all__ = ["PLANTS", "TRAJ_COLUMNS", "AttitudeRunner", "BatchRunner", "PlantRunner", "RunResult", "Runner",
           "ScenarioRefused", "generate", "load_batch", "make_plant", "write_outputs"]
