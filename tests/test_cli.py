"""The pdmp CLI as a user runs it: a real subprocess, JSON on the last line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def run_pdmp(*args: str, cwd: Path, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PDMP_CACHE_DIR=str(cache), MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "stack.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def last_json(proc: subprocess.CompletedProcess) -> dict:
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


def test_learn_plan_validate(workdir):
    cache = workdir / "cache"
    proc = run_pdmp(
        "learn", "hurdle-2d", "--out", str(workdir / "m.npz"), "--json", cwd=workdir, cache=cache
    )
    assert proc.returncode == 0, proc.stderr
    learned = last_json(proc)
    assert learned["demos"] == 3 and (workdir / "m.npz").exists()

    (workdir / "envs.json").write_text(json.dumps([{"height": 0.33}, {"height": 0.81}]))
    proc = run_pdmp(
        "plan",
        "hurdle-2d",
        "--env",
        "envs.json",
        "--model",
        "m.npz",
        "--out",
        "plans",
        "--plot",
        "plans/plot.png",
        "--json",
        cwd=workdir,
        cache=cache,
    )
    assert proc.returncode == 0, proc.stderr
    planned = last_json(proc)
    assert len(planned["plans"]) == 2
    for row in planned["plans"]:
        assert row["collision_free"] and row["plan_time_ms"] > 0 and row["path_length_m"] > 4.0
        assert 0.0 <= row["gp_variance"] <= 1.0
        header = Path(workdir / row["csv"]).read_text().splitlines()[0]
        assert header == "t,x,y"
    assert (workdir / "plans" / "plot.png").stat().st_size > 10_000

    proc = run_pdmp(
        "validate",
        "hurdle-2d",
        "--envs",
        "50",
        "--seed",
        "3",
        "--model",
        "m.npz",
        "--json",
        cwd=workdir,
        cache=cache,
    )
    assert proc.returncode == 0, proc.stderr
    report = last_json(proc)
    assert report["success_rate"] == 1.0
    assert {"min_clearance_m", "path_length_m", "demo_path_length_m", "plan_time_ms"} <= set(report)
    assert {"p50", "p90", "p99"} <= set(report["plan_time_ms"])


def test_errors_are_clear_and_exit_nonzero(workdir):
    cache = workdir / "cache"
    (workdir / "bad.json").write_text(json.dumps({"height": -1}))
    proc = run_pdmp("plan", "hurdle-2d", "--env", "bad.json", "--json", cwd=workdir, cache=cache)
    assert proc.returncode == 2
    assert "height: must be >= 0" in proc.stderr
    assert "error" in last_json(proc)
    proc = run_pdmp("learn", "no-such-scenario", cwd=workdir, cache=cache)
    assert proc.returncode == 2 and "unknown 'no-such-scenario'" in proc.stderr
    (workdir / "junk.npz").write_bytes(b"not a zip")
    (workdir / "ok.json").write_text(json.dumps({"height": 0.4}))
    proc = run_pdmp(
        "plan", "hurdle-2d", "--env", "ok.json", "--model", "junk.npz", cwd=workdir, cache=cache
    )
    assert proc.returncode == 2 and "truncated or corrupted" in proc.stderr


def test_demo_writes_a_plot(workdir):
    proc = run_pdmp("demo", "--out", "demo", "--json", cwd=workdir, cache=workdir / "cache")
    assert proc.returncode == 0, proc.stderr
    report = last_json(proc)
    assert report["success_rate"] == 1.0
    assert Path(workdir / report["plot"]).exists()


@pytest.mark.slow
def test_plan_streams_many_environments_without_keeping_their_trajectories(tmp_path):
    """100k environments in one call kept every plan in memory (~15 GB projected)."""

    def peak_mb(count: int) -> float:
        envs = [{"height": 0.1 + 0.9 * (k % 997) / 997} for k in range(count)]
        path = tmp_path / f"envs-{count}.json"
        path.write_text(json.dumps(envs))
        script = (
            "import resource, sys\n"
            "from stack.cli import main\n"
            f"code = main(['plan', 'hurdle-2d', '--env', {str(path)!r}, '--out', "
            f"{str(tmp_path / str(count))!r}, '--json'])\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, file=sys.stderr)\n"
            "sys.exit(code)\n")
        result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                                timeout=300, check=False)
        assert result.returncode == 0, result.stderr[-2000:]
        return float(result.stderr.strip().splitlines()[-1])

    small, large = peak_mb(200), peak_mb(2000)
    assert large - small < 40.0, (small, large)  # was ~36 KB a plan: +65 MB for 1800 more
    assert len(list((tmp_path / "2000").glob("*.csv"))) == 2000
