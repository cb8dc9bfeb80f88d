"""The job queue on a real local Ray head: submit, list, logs, wait, cancel, a killed worker.

One head per module, started by ``cluster/start-local.sh`` on free loopback ports in a
directory of its own and stopped by ``cluster/stop-local.sh``, which signals only that head's
process group (``ray stop`` would stop every Ray on the machine, other people's tests included).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from voar.jobs.local_head import free_ports
from voar.jobs.local_head import local_head as start_head

ROOT = Path(__file__).parents[1]
DEMO = ROOT / "jobs" / "demo-mill.toml"
FAST = ["site.cell_m=3", "optimizer.generations=10", "network.photos=30"]
#: Long enough (40 epochs) to kill a worker in the middle, short enough for the suite; from the
#: thesis' random start, so the job is its islands' search (the greedy seed is the driver's alone).
KILL = [
    "site.cell_m=3",
    "network.photos=30",
    "optimizer.generations=200",
    "optimizer.migration_interval=5",
    "optimizer.islands=2",
    'optimizer.init="random"',
]


@contextlib.contextmanager
def local_head(cpus: int = 2):
    """A Ray head from cluster/start-local.sh; yields (dashboard address, head directory)."""
    with start_head(cpus) as head:
        assert head.address == f"http://127.0.0.1:{head.dashboard_port}" and f"RAY_ADDRESS={head.address}" in head.stdout
        yield head.address, head.dir


@pytest.fixture(scope="module")
def head_and_dir():
    with local_head(2) as found:
        yield found


@pytest.fixture
def head(head_and_dir):
    return head_and_dir[0]


def run_voar(capsys, *args):
    """``voar ARGS`` in this process, the job commands registered; (exit code, stdout, stderr)."""
    from voar.cli import main

    with pytest.raises(SystemExit) as info:
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    return info.value.code, out, err


def sets(items) -> list[str]:
    return [arg for item in items for arg in ("--set", item)]


def poll(predicate, timeout_s: float, every_s: float = 0.2, what: str = "the condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"{what} did not happen within {timeout_s:.0f} s")


def reference_cmd(overrides, store: Path) -> list:
    """``voar plan`` of an uninterrupted run of the same job on the in-process backend, into
    ``store`` (same seed, same result)."""
    return [
        sys.executable,
        "-m",
        "voar.cli",
        "plan",
        DEMO,
        "--quiet",
        "--json",
        *sets([*overrides, 'optimizer.backend="inprocess"', f'store.path="{store}"']),
    ]


def stored_poses(store: Path, run_id: str) -> np.ndarray:
    from voar.store import RunStore

    t = RunStore(store).table("cameras", run_id)
    return np.column_stack([t.column(c).to_numpy() for c in ("x", "y", "z", "yaw_deg", "pitch_deg")])


# ------------------------------------------------------------------------------ tests


def test_a_job_outlives_its_submitter_survives_a_killed_worker_and_keeps_its_champion(head_and_dir, tmp_path, capsys, beside):
    from ray.util.state import list_actors

    from voar.jobs import queue

    # The uninterrupted run the champion is checked against plans beside the job (on the
    # cores the job's start and its waits leave free).
    reference = beside(reference_cmd(KILL, tmp_path / "reference"))
    head, head_dir = head_and_dir
    store = tmp_path / "store"
    marker = head_dir / "pwned"
    # The spec is data: a job name made of shell syntax must reach the cluster as text only.
    # (Without a '/': mission file names are made from the job name.)
    job = tmp_path / "evil.toml"
    evil = 'name = "x$(touch pwned)`touch pwned`;touch pwned"'
    job.write_text(DEMO.read_text().replace('name = "demo-mill"', evil))
    overrides = [*KILL, f'store.path="{store}"']
    # A progress line every epoch (200 generations take seconds here): the kill lands mid-run.
    runtime_env = tmp_path / "runtime-env.yaml"
    runtime_env.write_text('env_vars:\n  VOAR_PROGRESS_S: "0"\n')
    submitted = subprocess.run(
        [sys.executable, "-m", "voar.cli", "submit", job, "--address", head, "--json", "--runtime-env", runtime_env, *sets(overrides)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert submitted.returncode == 0, submitted.stderr
    info = json.loads(submitted.stdout)  # the submitting process has exited; the job runs on
    job_id, run_id = info["job_id"], info["run_id"]
    assert info["store"] == str(store)

    client = queue.connect(head)
    poll(lambda: int((queue.last_progress(queue.job_logs(client, job_id)) or "0/").split("/")[0]) >= 20, 120, 0.1, "generation 20")
    ray_job = client.get_job_info(job_id).job_id
    actors = list_actors(address=head, filters=[("class_name", "=", "_IslandActor"), ("state", "=", "ALIVE"), ("job_id", "=", ray_job)])
    assert len(actors) == 2
    os.kill(int(actors[0].pid), signal.SIGKILL)
    killed_at = queue.last_progress(queue.job_logs(client, job_id))

    code, out, err = run_voar(capsys, "jobs", "--address", head, "--json")
    assert code == 0, err
    row = next(r for r in json.loads(out) if r["job_id"] == job_id)
    assert row["kind"] == "plan" and row["run_id"] == run_id
    assert row["status"] == "RUNNING", "the job ended before its worker was killed"
    assert row["progress"].endswith("/200 generations")

    code, out, err = run_voar(capsys, "wait", job_id, "--address", head, "--json")
    assert code == 0, err
    waited = json.loads(out)
    assert waited["status"] == "SUCCEEDED" and waited["result"]["run_id"] == run_id
    assert waited["result"]["optimizer"]["backend"] == "ray" and waited["result"]["optimizer"]["generations"] == 200

    code, logs, err = run_voar(capsys, "logs", job_id, "--address", head)
    assert code == 0
    assert "its Ray actor died" in logs and "restarting it from the epoch's checkpoint" in logs, f"killed at {killed_at}"
    assert "voar-progress: 200/200 generations" in logs
    assert not marker.exists()

    # The killed island redid its epoch from the checkpoint: the champion is an uninterrupted run's.
    code, out, err = reference()
    assert code == 0, err
    expected = stored_poses(tmp_path / "reference", json.loads(out)["run_id"])
    assert np.array_equal(stored_poses(store, run_id), expected)

    from voar.store import RunStore

    stored = RunStore(store).run(run_id)
    assert stored["status"] == "ok" and 'optimizer.backend="ray"' in stored["overrides"]


def test_cancel_stops_a_job_and_leaves_its_checkpoint_to_resume(head, tmp_path, capsys):
    from voar.jobs import queue

    store = tmp_path / "store"
    overrides = [*KILL, "optimizer.generations=20000", f'store.path="{store}"']
    code, out, err = run_voar(capsys, "submit", DEMO, "--address", head, *sets(overrides))
    assert code == 0, err
    job_id = out.strip()
    assert job_id.startswith("voar-plan-") and "voar logs" in err
    client = queue.connect(head)
    poll(lambda: queue.last_progress(queue.job_logs(client, job_id)), 120, what="the first epoch")

    code, out, err = run_voar(capsys, "cancel", job_id, "--address", head)
    assert code == 0 and "stop requested" in err
    code, out, err = run_voar(capsys, "wait", job_id, "--address", head)
    assert code == 1 and f"job {job_id} stopped" in err
    partial = list(store.glob(".partial-*/checkpoint.pkl"))
    assert len(partial) == 1, "a stopped run keeps its checkpoint for voar submit --resume"
    code, out, err = run_voar(capsys, "cancel", job_id, "--address", head)
    assert code == 0 and "already ended (STOPPED)" in err


def test_user_errors_are_one_line_and_exit_2(head, tmp_path, capsys):
    code, out, err = run_voar(capsys, "wait", "voar-plan-nope", "--address", head)
    assert code == 2 and "has no job 'voar-plan-nope'" in err and err.count("\n") == 1
    code, out, err = run_voar(capsys, "logs", "nope", "--address", head)
    assert code == 2 and "has no job 'nope'" in err

    (dead,) = free_ports(1)
    code, out, err = run_voar(capsys, "jobs", "--address", f"http://127.0.0.1:{dead}")
    assert code == 2 and f"No Ray cluster answers at http://127.0.0.1:{dead}" in err and "cluster/start-local.sh" in err

    code, out, err = run_voar(capsys, "submit", tmp_path / "missing.toml", "--address", head)
    assert code == 2 and "does not exist" in err
    code, out, err = run_voar(capsys, "submit", DEMO, "--address", head, "--set", "network.photos=0")
    assert code == 2 and "network.photos" in err
    code, out, err = run_voar(capsys, "submit", DEMO, "--address", head, "--runtime-env", tmp_path / "none.yaml")
    assert code == 2 and "Runtime environment file" in err


def test_a_submission_carries_the_job_as_data_in_a_fixed_entrypoint(tmp_path):
    from voar.jobs.queue import ENTRYPOINTS, plan_request

    request = plan_request(DEMO, FAST, cwd=tmp_path, runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    assert request["entrypoint"] == ENTRYPOINTS["plan"] == "python -m voar.jobs.entry plan"
    env = request["runtime_env"]["env_vars"]
    assert env["OMP_NUM_THREADS"] == "1" and env["VOAR_JOB_TEXT"] == DEMO.read_text()
    overrides = json.loads(env["VOAR_JOB_OVERRIDES"])
    assert overrides[-2:] == ['optimizer.backend="ray"', f'store.path="{(tmp_path / "runs").resolve()}"']
    assert env["VOAR_JOB_BASE_DIR"] == str(DEMO.resolve().parent) and request["metadata"]["voar_run_id"] == env["VOAR_RUN_ID"]

    uploaded = plan_request(DEMO, FAST, working_dir=ROOT, cwd=tmp_path)
    assert uploaded["runtime_env"]["working_dir"] == str(ROOT) and uploaded["runtime_env"]["env_vars"]["VOAR_JOB_BASE_DIR"] == str(
        DEMO.resolve().parent.relative_to(ROOT)
    )


def test_the_cluster_examples_are_what_ray_accepts():
    import jsonschema
    import ray.autoscaler
    import yaml
    from ray.runtime_env import RuntimeEnv

    from voar.jobs.queue import load_runtime_env

    schema = json.loads((Path(ray.autoscaler.__file__).parent / "ray-schema.json").read_text())
    for name in ("cluster.yaml", "cluster-aws.yaml"):
        config = yaml.safe_load((ROOT / "cluster" / name).read_text())
        jsonschema.validate(config, schema)
        starts = " ".join(config["head_start_ray_commands"])
        assert "--dashboard-host=127.0.0.1" in starts, f"{name}: the Jobs API stays on the head's loopback"
    env = load_runtime_env(ROOT / "cluster" / "runtime-env.yaml")
    assert RuntimeEnv(**env)["pip"]["packages"] and not [k for k in env["env_vars"] if k.startswith("VOAR_")]
