"""Campaigns on a Dask cluster (``--scheduler``, rfob_cli/simulation/distributed.py) on a LocalCluster.

Two workers of one thread each in this process (``processes=False``: no
start-up of worker processes, the tasks still go through the scheduler over
TCP, so a subprocess ``rfob`` reaches it too).  Per-run results must be
bit-identical to the local run; a bad address fails with one line and exit
2 (not a hang); an interrupted campaign leaves no task on the cluster.
"""

import json
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import wait_for
from typer.testing import CliRunner

import rfob_cli as api
from rfob_cli.simulation import distributed
from rfob_cli.cli.app import app
from rfob_cli.errors import ClusterError, ParameterError
from rfob_cli.simulation.run import ValidationTolerance
from rfob_cli.simulation.montecarlo import BatchOutcome, Campaign, MonteCarloSpec, monte_carlo, run_batch

SCRIPT = shutil.which("rfob", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
HANG_GUARD_S = 120  # a subprocess still running then has hung (not a timing assertion)
MC_ARGS = ["simulate", "--runs", "60", "--mass-tol", "0.2", "--thrust-tol", "0.1", "--k-env-range", "1e3:1e5",
           "--d-env-range", "0.5:5", "--noise-std", "1e-8", "--duration", "0.2", "--seed", "11", "--json"]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                      dashboard_address=None) as lc:
        yield lc


@pytest.fixture()
def client(cluster):
    c = distributed.connect(cluster.scheduler_address)
    yield c
    c.close()


def _tasks(client):
    return client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))


def _rfob(*args, **kw):
    assert SCRIPT, "the rfob console script is not installed: run `pip install .` first"
    return subprocess.run([SCRIPT, *args], capture_output=True, text=True, timeout=HANG_GUARD_S, **kw)


def _without_wall_time(stdout):
    doc = json.loads(stdout)
    doc["result"].pop("wall_time_s")
    return doc


MC_FIELDS = ("mass_kg", "thrust_n_per_a", "stiffness_n_per_m", "damping_n_s_per_m", "coulomb_n", "validated",
             "diverged", "overshoot_percent", "rms_deviation_n", "impact_force_n")


def _campaign_args():
    loop = api.design(objective="paper").loop
    spec = MonteCarloSpec(n_runs=37, seed=5, mass_tolerance=0.3, thrust_tolerance=0.1,
                          stiffness_range_n_per_m=(1e3, 3e5), damping_range_n_s_per_m=(0.0, 5.0),
                          coulomb_range_n=(0.0, 0.05))
    kw = dict(settings=api.SimulationSettings(duration_s=0.2), sensor=api.Sensor(noise_std_m=1e-8, seed=3))
    return loop, spec, kw


def test_monte_carlo_on_the_cluster_is_bit_identical_per_run(client):
    loop, spec, kw = _campaign_args()
    local = monte_carlo(loop, spec, **kw)
    # odd batch sizes: batches straddle the local ones, results arrive out of order
    remote = monte_carlo(loop, spec, **kw, runner=distributed.runner(client), batch_size=5)
    for name in MC_FIELDS:
        assert np.array_equal(getattr(local, name), getattr(remote, name), equal_nan=True), name
    assert remote.worst_case == local.worst_case
    assert (remote.n_validated, remote.n_diverged, remote.samples_simulated) == \
        (local.n_validated, local.n_diverged, local.samples_simulated)
    assert 0 < local.n_validated < spec.n_runs  # the campaign discriminates: both verdicts occur
    assert wait_for(lambda: _tasks(client) == 0)  # nothing left on the cluster


def test_draws_depend_only_on_seed_and_run_index():
    loop, spec, kw = _campaign_args()
    whole = monte_carlo(loop, spec, **kw, workers=1)
    longer = monte_carlo(loop, MonteCarloSpec(**{**spec.__dict__, "n_runs": 50}), **kw, batch_size=7)
    for name in MC_FIELDS:
        assert np.array_equal(getattr(whole, name), getattr(longer, name)[:spec.n_runs], equal_nan=True), name
    other_seed = monte_carlo(loop, MonteCarloSpec(**{**spec.__dict__, "seed": 6}), **kw)
    assert not np.array_equal(whole.mass_kg, other_seed.mass_kg)


def test_a_batch_and_its_errors_pickle():
    # what a worker process receives and returns
    loop, spec, kw = _campaign_args()
    campaign = Campaign(
        loop, spec, api.Plant(mass_kg=loop.mass_kg, thrust_coefficient_n_per_a=loop.thrust_n_per_a),
        api.Environment(stiffness_n_per_m=loop.k_env_n_per_m, damping_n_s_per_m=loop.d_env_n_s_per_m),
        api.Reference(), api.SimulationSettings(duration_s=0.2, sample_time_s=loop.sample_time_s), kw["sensor"],
        False, api.ClosedLoopModel.from_loop(loop), ValidationTolerance())
    again = pickle.loads(pickle.dumps(campaign))
    a, b = run_batch(campaign, 3, 9), run_batch(again, 3, 9)
    assert isinstance(pickle.loads(pickle.dumps(a)), BatchOutcome)
    for name in MC_FIELDS:
        assert np.array_equal(a.columns[name], b.columns[name], equal_nan=True)
    err = pickle.loads(pickle.dumps(ParameterError("settings.duration_s", "0 is invalid")))
    assert (err.parameter, err.detail, str(err)) == ("settings.duration_s", "0 is invalid",
                                                     "settings.duration_s: 0 is invalid")


def test_keep_runs_false_keeps_the_summary_only():
    loop, spec, kw = _campaign_args()
    full = monte_carlo(loop, spec, **kw)
    brief = monte_carlo(loop, spec, **kw, keep_runs=False)
    assert brief.mass_kg is None and brief.overshoot_percent is None
    assert {k: v for k, v in brief.summary().items() if k != "wall_time_s"} == \
        {k: v for k, v in full.summary().items() if k != "wall_time_s"}


def test_simulate_runs_on_a_scheduler_prints_the_local_document(cluster):
    local = _rfob(*MC_ARGS)
    remote = _rfob(*MC_ARGS, "--scheduler", cluster.scheduler_address)
    assert remote.returncode == local.returncode, remote.stderr
    assert local.returncode in (0, 1) and remote.stderr == ""
    assert _without_wall_time(remote.stdout) == _without_wall_time(local.stdout)


def test_sweep_on_the_cluster_is_bit_identical(client):
    # a million-point range's neighbourhood of K_env = 40 N/m, where the fast path falls back to the scalar design
    values = api.env_range(10.0, 1e6, 1_000_000)[120_400 - 2 * 8192:120_400 + 8192 + 17]
    kw = dict(objective="paper")
    local = api.sweep("stiff-damping", values, **kw)
    remote = api.sweep("stiff-damping", values, **kw, runner=distributed.runner(client), span=8192)
    small = api.env_range(10.0, 1e6, 300)
    local_vf = api.sweep("stiff-damping", small, velocity_filter=True)
    remote_vf = api.sweep("stiff-damping", small, velocity_filter=True, runner=distributed.runner(client))
    for a, b in ((local, remote), (local_vf, remote_vf)):
        for name, value in a.columns().items():
            assert np.array_equal(value, b.columns()[name], equal_nan=True), name
        assert np.array_equal(a.fallback, b.fallback)
        if a.poles_with_velocity_filter is not None:
            assert np.array_equal(a.poles_with_velocity_filter, b.poles_with_velocity_filter, equal_nan=True)
    assert local.fallback.size > 0  # the scalar fallback ran inside the spans too


def test_sweep_on_a_scheduler_prints_the_local_document(cluster):
    args = ["sweep", "--objective", "paper", "--points", "400", "--json"]
    local, remote = _rfob(*args), _rfob(*args, "--scheduler", cluster.scheduler_address)
    assert (remote.returncode, remote.stderr) == (local.returncode, "")
    assert json.loads(remote.stdout) == json.loads(local.stdout)


@pytest.mark.parametrize("address, why", [
    ("garbage:::", "malformed HOST"), ("localhost", "missing HOST or PORT"), ("http://h:8786", "scheme 'http'"),
    ("tcp://h:99999", "PORT must be an integer"), ("", "empty address")])
def test_malformed_address_is_one_line_and_exit_2(address, why):
    r = _rfob("simulate", "--runs", "2", "--duration", "0.2", "--scheduler", address)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [r.stderr.strip()] and r.stderr.startswith("rfob: error: --scheduler: ")
    assert why in r.stderr


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_times_out_with_exit_2():
    address = f"tcp://127.0.0.1:{_closed_port()}"
    r = _rfob("sweep", "--points", "10", "--scheduler", address)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [f"rfob: error: --scheduler {address}: no Dask scheduler reached within "
                                     f"{distributed.CONNECT_TIMEOUT_S:g} s ({r.stderr.split(' (', 1)[1].strip()}"]
    with pytest.raises(ClusterError, match=r"no Dask scheduler reached within 0\.5 s"):
        distributed.connect(address, timeout=0.5)


def test_scheduler_without_runs_is_refused():
    r = CliRunner().invoke(app, ["simulate", "--duration", "0.2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert r.exit_code == 2
    assert r.stderr == "rfob: error: --scheduler distributes a Monte Carlo campaign; give --runs N\n"


def test_scheduler_without_the_extra_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    for args in (["simulate", "--runs", "2", "--duration", "0.2"], ["sweep", "--points", "10"]):
        r = CliRunner().invoke(app, [*args, "--scheduler", "tcp://127.0.0.1:8786"])
        assert r.exit_code == 2 and r.stdout == ""
        assert r.stderr == "rfob: error: --scheduler needs Dask distributed: pip install '.[distributed]'\n"


def test_commands_without_scheduler_do_not_import_dask():
    code = ("import sys; sys.argv = ['rfob', 'simulate', '--runs', '2', '--duration', '0.2', '--json'];"
            "from rfob_cli.cli import main\ntry: main()\nexcept SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')), file=sys.stderr)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert r.stderr.strip() == "[]"


def test_interrupted_campaign_cancels_its_futures(client):
    loop, spec, kw = _campaign_args()
    spec = MonteCarloSpec(**{**spec.__dict__, "n_runs": 400})
    seen = []

    def progress(n):
        seen.append(n)
        assert _tasks(client) > 0  # batches still queued on the cluster
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        monte_carlo(loop, spec, **kw, runner=distributed.runner(client), batch_size=4, progress=progress)
    assert seen == [4]
    assert wait_for(lambda: _tasks(client) == 0), "futures left on the cluster"


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_signal_during_a_distributed_campaign(cluster, client, sig, code, word):
    proc = subprocess.Popen([SCRIPT, "simulate", "--runs", "100000", "--duration", "0.3", "--json",
                             "--scheduler", cluster.scheduler_address],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: _tasks(client) > 1 or proc.poll() is not None), "the campaign did not start"
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert err.splitlines() == [f"rfob: {word} ({sig.name})"] and out == ""
    assert wait_for(lambda: _tasks(client) == 0), "futures left on the cluster"
