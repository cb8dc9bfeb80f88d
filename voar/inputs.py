"""What a job names, made real: its camera, its site and its grid settings.

Every command that runs a job (plan, grid, evaluate, audit, simulate) starts here, so they all
read the job the same way.
"""

from __future__ import annotations

from voar.camera import Camera, custom_camera, get_camera
from voar.config import Job
from voar.site import Site, build_site


def camera_for(job: Job) -> Camera:
    """The job's camera: a custom one if ``[camera.custom]`` is given, else the catalog model."""
    spec = job.spec.camera
    if spec.custom is not None:
        return custom_camera(**spec.custom.model_dump())
    return get_camera(spec.model)


def site_for(job: Job) -> Site:
    """The job's site, its relative paths taken from the job file's folder."""
    return build_site(job.spec.site, resolve=job.resolve)


def grid_spec_for(job: Job):
    """The job's grid settings, with the photo count defaulting to the network's."""
    spec = job.spec.grid
    if spec.photos is None and spec.altitude_agl_m is None and spec.gsd_m is None:
        return spec.model_copy(update={"photos": job.spec.network.photos})
    return spec
