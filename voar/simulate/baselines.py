"""The networks a plan is judged beside, at its photo count: what a surveyor would otherwise fly.

- ``grid``: the run's standard nadir grid (``grid.csv``, planned with the run);
- ``oblique-grid``: the five-direction oblique survey of ground stations
  (``voar.obliques.five_direction_grid``), at the plan's photo count;
- ``greedy``: VOAR's lazy greedy network alone (``optimizer.method = "greedy"``), the search's
  start, at the plan's photo count.

The plan is judged against each, so that what the search buys over its own start and over the
surveys flown today shows in the model, not only in the score.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import Job
    from voar.kernels.scene import Scene
    from voar.site import Site

#: Every network ``voar simulate`` can judge, in the order its tables show them.
NETWORK_LABELS = ("plan", "grid", "oblique-grid", "greedy")
#: How the tables name them.
NETWORK_NAMES = {"plan": "optimised", "grid": "nadir grid", "oblique-grid": "oblique grid", "greedy": "greedy"}


def nadir_grid(job: Job, site: Site, camera: Camera, photos: int, held: np.ndarray) -> np.ndarray:
    """The run's grid (``held``), planned again at ``photos`` if the plan has fewer photos
    than it (duplicates left out) and the grid's count follows the plan's."""
    from voar.grid import standard_grid
    from voar.inputs import grid_spec_for

    spec = grid_spec_for(job)
    if held.shape[0] == photos or spec.photos is None or job.spec.grid.photos is not None:
        return held
    return standard_grid(site, camera, spec.model_copy(update={"photos": int(photos)}), job.spec.network).poses


def oblique_grid(job: Job, site: Site, camera: Camera, photos: int) -> np.ndarray:
    """(photos, 5) poses of the five-direction oblique grid with the job's grid settings."""
    from voar.inputs import grid_spec_for
    from voar.obliques import five_direction_grid

    spec = grid_spec_for(job)
    # At the plan's photo count, unless the job fixes the grid's height (or its GSD).
    if spec.altitude_agl_m is None and spec.gsd_m is None:
        spec = spec.model_copy(update={"photos": int(photos)})
    return five_direction_grid(site, camera, spec, job.spec.network).poses


def greedy_network(job: Job, site: Site, camera: Camera, scene: Scene, photos: int) -> np.ndarray:
    """(<= photos, 5) poses of the lazy greedy network the search starts from."""
    from voar.optimize.greedy import greedy
    from voar.optimize.problem import problem_for
    from voar.optimize.search import threads_for

    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    found = greedy(scene, problem, site, camera, n_photos=int(photos), threads=threads_for(job))
    return np.asarray(found.poses, dtype=np.float64)
