"""What a job names, made real: its camera, its site and its grid settings, and for a run
the whole problem (``load_inputs``: the first stage of ``run_job``).

Every command that runs a job (plan, grid, evaluate, audit, simulate) starts here, so they all
read the job the same way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from voar.camera import Camera, custom_camera, get_camera
from voar.config import Job
from voar.site import Site, build_site

if TYPE_CHECKING:
    from voar.config import GridSpec


@dataclass(frozen=True)
class Inputs:
    """A run's problem: the site, the camera, the privacy setup, the scene the networks are
    scored on and the genome's problem (bounds, decoding, the flight term)."""

    site: Site
    camera: Camera
    privacy: Any  # voar.privacy.Privacy
    scene: Any  # voar.kernels.scene.Scene
    problem: Any  # voar.optimize.problem.Problem


def load_inputs(job: Job, say: Callable[[str], object] | None = None) -> Inputs:
    """Load stage: read the site and camera, set up privacy, build the scene and the problem."""
    from voar.kernels.scene import scene_for
    from voar.optimize.flight import flight_term_for
    from voar.optimize.problem import problem_for
    from voar.privacy import privacy_setup

    spec = job.spec
    camera = camera_for(job)
    if say is not None:
        say(f"loading site ({spec.site.demo or spec.site.aoi}) ...")
    site = site_for(job)
    privacy = privacy_setup(job, site, camera)
    scene = scene_for(site, camera, spec.camera, spec.fitness, weights=privacy.weights, **privacy.scene_args)
    problem = problem_for(site, camera, spec.network, spec.fitness.objective)
    problem = dataclasses.replace(problem, flight=flight_term_for(site, scene, spec, camera))
    return Inputs(site=site, camera=camera, privacy=privacy, scene=scene, problem=problem)


def camera_for(job: Job) -> Camera:
    """The job's camera: a custom one if ``[camera.custom]`` is given, else the catalog model."""
    spec = job.spec.camera
    if spec.custom is not None:
        return custom_camera(**spec.custom.model_dump())
    return get_camera(spec.model)


def site_for(job: Job) -> Site:
    """The job's site, its relative paths taken from the job file's folder."""
    return build_site(job.spec.site, resolve=job.resolve)


def grid_spec_for(job: Job) -> GridSpec:
    """The job's grid settings: unless the grid's height is given, it flies at the height
    giving ``network.gsd_cm`` if the job sets one, else with the network's photo count."""
    spec = job.spec.grid
    if spec.photos is None and spec.altitude_agl_m is None and spec.gsd_m is None:
        if job.spec.network.gsd_cm is not None:
            return spec.model_copy(update={"gsd_m": job.spec.network.gsd_cm / 100.0})
        return spec.model_copy(update={"photos": job.spec.network.photos})
    return spec
