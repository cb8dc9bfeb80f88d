"""The search's flight-time estimate: the compiled kernel against its NumPy twin, against the
exact tour on small networks, and against the real route on the demo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voar.config import load_job
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.kernels import reference
from voar.kernels.flight import flight_estimate_s, leg_costs
from voar.route.estimate import flight_estimate_for
from voar.route.tour import held_karp

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


def random_network(rng, n):
    pos = np.column_stack([rng.uniform(0, 250, n), rng.uniform(0, 250, n), rng.uniform(1400, 1440, n)])
    return pos, rng.uniform(-30, 400, n)  # headings outside [0, 360) are turned into it


@pytest.mark.parametrize("seed", range(6))
def test_kernel_matches_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 3, 7, 25, 60):
        pos, yaw = random_network(rng, n)
        home = np.array([rng.uniform(0, 250), rng.uniform(0, 250), 1405.0])
        params = np.array(
            [
                rng.uniform(2, 12),
                rng.uniform(1, 4),
                rng.uniform(0.5, 3),
                rng.uniform(20, 120),
                rng.uniform(0, 8),
                np.nan if seed % 2 else rng.uniform(0, 360),
            ]
        )
        fast = flight_estimate_s(pos, yaw, home, params, 7.5)
        slow = reference.flight_estimate_s(pos, yaw, home, params, 7.5)
        assert fast == pytest.approx(slow, rel=1e-12, abs=1e-9)


def test_estimate_is_a_real_tour_no_shorter_than_the_exact_one():
    """On networks small enough for Held-Karp the estimate flies a tour: never below the optimum,
    and 2-opt leaves it close."""
    rng = np.random.default_rng(7)
    gaps = []
    for _ in range(20):
        pos, yaw = random_network(rng, 8)
        home = np.array([0.0, 0.0, 1405.0])
        params = np.array([5.0, 2.5, 1.5, 60.0, 5.0, np.nan])
        cost = leg_costs(pos, yaw, home, params)
        _, best = held_karp(cost, 0)
        est = flight_estimate_s(pos, yaw, home, params, 0.0)
        assert est >= best - 1e-9
        gaps.append(est / best - 1.0)
    assert np.median(gaps) < 0.02 and max(gaps) < 0.15


def test_estimate_is_close_to_the_route_of_the_demo_grid():
    from voar.grid import standard_grid
    from voar.route.plan import plan_route

    job = load_job(DEMO, ["site.cell_m=2"])
    site, camera = site_for(job), camera_for(job)
    grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network).poses
    route = plan_route(site, grid, job.spec.route, job.spec.network)
    estimate = flight_estimate_for(site, job.spec.route).of(grid)
    assert estimate == pytest.approx(route.time_s, rel=0.05)
