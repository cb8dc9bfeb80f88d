"""Shared helpers: real GeoTIFFs written with rasterio, AOI files, and a CLI runner."""

from __future__ import annotations

import json
import os
import subprocess

# Ray on this machine stays on loopback: with this set (before Ray is imported) a local Ray
# instance takes 127.0.0.1 as its node's address, where Ray 2.61 would otherwise resolve
# 127.0.0.1 to the machine's outward interface and listen there.  Ray workers inherit it.
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine

from voar.cli import main

DATA = Path(__file__).parent / "data"


def write_geotiff(path, heights, transform, crs, nodata=None, dtype="float32"):
    """Write a one-band GeoTIFF (``crs`` None writes a raster without a CRS)."""
    heights = np.asarray(heights)
    ny, nx = heights.shape
    profile = dict(driver="GTiff", width=nx, height=ny, count=1, dtype=dtype, transform=transform)
    if crs is not None:
        profile["crs"] = crs
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(heights.astype(dtype), 1)
    return Path(path)


def write_geojson_polygon(path, ring_lonlat, name="aoi"):
    ring = [list(map(float, p)) for p in ring_lonlat]
    if ring[0] != ring[-1]:
        ring.append(ring[0])
    doc = {"type": "Feature", "properties": {"name": name}, "geometry": {"type": "Polygon", "coordinates": [ring]}}
    Path(path).write_text(json.dumps(doc))
    return Path(path)


def write_job(path, text):
    Path(path).write_text(text)
    return Path(path)


def run_cli(args, capsys):
    """Run ``voar ARGS`` in-process; return (exit code, stdout, stderr)."""
    with pytest.raises(SystemExit) as info:
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    return info.value.code, out, err


def run_cli_module(args):
    """``voar ARGS`` in-process for module fixtures, which cannot use capsys: (exit code, stdout, stderr)."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            return exc.code, out.getvalue(), err.getvalue()
    return 0, out.getvalue(), err.getvalue()


@pytest.fixture
def cli(capsys):
    return lambda *args: run_cli(args, capsys)


@pytest.fixture
def beside(tmp_path):
    """Commands run beside the test: ``done = beside(cmd)`` starts one (its output kept in
    files), ``code, out, err = done()`` waits for it.  Any still running when the test ends is
    killed."""
    procs = []

    def start(cmd):
        out_path, err_path = tmp_path / f"beside-{len(procs)}.out", tmp_path / f"beside-{len(procs)}.err"
        with open(out_path, "w") as out, open(err_path, "w") as err:
            proc = subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=err)
        procs.append(proc)

        def done(timeout_s: float = 600):
            code = proc.wait(timeout=timeout_s)
            return code, out_path.read_text(), err_path.read_text()

        return done

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


__all__ = ["Affine", "DATA", "write_geotiff", "write_geojson_polygon", "write_job", "run_cli", "run_cli_module"]
