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
from voar.route.flight import FlightModel
from voar.route.tour import held_karp

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


def random_network(rng, n):
    pos = np.column_stack([rng.uniform(0, 250, n), rng.uniform(0, 250, n), rng.uniform(1400, 1440, n)])
    yaw = rng.uniform(-30, 400, n)  # headings outside [0, 360) are turned into it
    yaw[: n // 2] = 90.0  # half share one heading, so some photos are taken on the move
    pitch = np.where(rng.uniform(size=n) < 0.5, -90.0, rng.uniform(-90, -30, n))
    return pos, yaw, pitch, rng.uniform(1.0, 8.0, n)


def random_params(rng, home_yaw, on_the_move=True):
    model = FlightModel(
        speed_mps=rng.uniform(2, 12),
        climb_mps=rng.uniform(1, 4),
        descent_mps=rng.uniform(0.5, 3),
        yaw_rate_dps=rng.uniform(20, 120),
        gimbal_rate_dps=rng.uniform(20, 90),
        accel_mps2=rng.uniform(1, 4),
        jerk_mps3=rng.uniform(0.5, 3),
        settle_s=rng.uniform(0, 2),
        hold_s=rng.uniform(0, 4),
        photo_interval_s=rng.uniform(0.5, 3),
        photos_on_the_move=on_the_move,
        pass_speed_max_mps=rng.uniform(2, 6) if rng.uniform() < 0.5 else None,
    )
    return model.params(home_yaw)


@pytest.mark.parametrize("seed", range(6))
def test_kernel_matches_the_python_reference(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 3, 7, 25, 60):
        pos, yaw, pitch, v_pass = random_network(rng, n)
        home = np.array([rng.uniform(0, 250), rng.uniform(0, 250), 1405.0])
        params = random_params(rng, np.nan if seed % 2 else rng.uniform(0, 360), on_the_move=seed % 3 != 0)
        fast = flight_estimate_s(pos, yaw, pitch, v_pass, home, params, 7.5)
        slow = reference.flight_estimate_s(pos, yaw, pitch, v_pass, home, params, 7.5)
        assert fast == pytest.approx(slow, rel=1e-9, abs=1e-9)


def test_estimate_is_a_real_tour_no_shorter_than_the_exact_one():
    """On networks small enough for Held-Karp the estimate flies a tour: never below the optimum,
    and 2-opt leaves it close."""
    rng = np.random.default_rng(7)
    gaps = []
    for _ in range(20):
        pos, yaw, pitch, v_pass = random_network(rng, 8)
        home = np.array([0.0, 0.0, 1405.0])
        params = FlightModel(speed_mps=5.0, photos_on_the_move=True).params()
        cost = leg_costs(pos, yaw, pitch, v_pass, home, params)
        _, best = held_karp(cost, 0)
        est = flight_estimate_s(pos, yaw, pitch, v_pass, home, params, 0.0)
        assert est >= best - 1e-9
        gaps.append(est / best - 1.0)
    assert np.median(gaps) < 0.02 and max(gaps) < 0.15


def test_estimate_is_close_to_the_route_of_the_demo_grid():
    from voar.grid import standard_grid
    from voar.route.plan import plan_route

    job = load_job(DEMO, ["site.cell_m=2"])
    site, camera = site_for(job), camera_for(job)
    grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network).poses
    route = plan_route(site, grid, job.spec.route, job.spec.network, camera)
    estimate = flight_estimate_for(site, job.spec.route, camera).of(grid)
    assert estimate == pytest.approx(route.time_s, rel=0.05)
