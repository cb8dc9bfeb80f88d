"""``voar simulate``: a virtual survey that judges a plan by the 3D model it would give.

true scene (``truth``) -> renders (``render``, ``texture``) -> COLMAP SfM (``sfm``) -> dense
stereo (``dense``) -> error against the truth (``measure``), with the kernels' visibility
checked against the truth on the way (``visibility``); ``run`` ties them to a recorded run.
"""

from pathlib import Path
from typing import Any

from voar.simulate.profiles import PROFILES, Profile, get_profile

__all__ = ["PROFILES", "Profile", "get_profile", "simulate_run"]


def simulate_run(*args: Any, **kwargs: Any) -> tuple[dict[str, Any], Path | None]:
    """See ``voar.simulate.run.simulate_run`` (imported lazily: it pulls in the optional extras)."""
    from voar.simulate.run import simulate_run as run

    return run(*args, **kwargs)
