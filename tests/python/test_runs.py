# maorl.run / resume / verify / read_snapshot / read_metrics against the CLI.
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import maorl
from conftest import cli, cli_values


def final_snapshot(run_dir):
    names = sorted(os.listdir(os.path.join(run_dir, "snapshots")))
    return os.path.join(run_dir, "snapshots", names[-1])


@pytest.mark.parametrize("agent", ["online", "offline"])
def test_run_from_python_gives_the_cli_state_hash(tmp_path, agent):
    printed = cli_values(cli("run", "--env", "v1", "--agent", agent, "--episodes", 3, "--seed", 0,
                             "--out", tmp_path / "cli").stdout)
    summary = maorl.run(env="v1", agent=agent, episodes=3, seed=0, out=tmp_path / "py")
    assert summary["run_dir"] == str(tmp_path / "py")
    assert summary["state_hash"] == printed["state_hash"]
    assert summary["episodes"] == 3 and summary["agent"] == agent and summary["isa"] == maorl.isa
    snap = maorl.read_snapshot(final_snapshot(tmp_path / "py"))
    assert snap["state_hash"] == int(printed["state_hash"], 16)
    assert snap["step"] == summary["steps"]
    assert "[run]" in snap["config"] and 'agent = "%s"' % agent in snap["config"]
    # named state arrays, zero-copy and read-only
    w = snap["dqn_weights"]
    assert w.dtype == np.float32 and w.ndim == 1 and w.size > 100
    assert not w.flags.owndata and not w.flags.writeable
    if agent == "online":
        assert snap["replay_s"].shape[1] == 3 and snap["replay_size"][0] > 0
    # the same files as the CLI's run (apart from the wall-clock column)
    with open(tmp_path / "cli" / "config.toml") as a, open(tmp_path / "py" / "config.toml") as b:
        assert a.read() == b.read()
    metrics = maorl.read_metrics(tmp_path / "py")
    cli_metrics = maorl.read_metrics(tmp_path / "cli")
    assert len(metrics) == 3
    assert list(metrics["state_hash"]) == list(cli_metrics["state_hash"])
    assert int(metrics["state_hash"][-1]) == snap["state_hash"]
    assert maorl.verify(tmp_path / "py") is True


def test_run_overrides_and_a_config_file(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text('[run]\nenv = "v1"\nagent = "online"\nepisodes = 2\n[dqn]\nlr = 0.0005\n')
    printed = cli_values(cli("run", "--config", config, "--set", "dqn.batch_size=16", "--seed", 2,
                             "--out", tmp_path / "cli").stdout)
    a = maorl.run(config, seed=2, dqn_batch_size=16, out=tmp_path / "a")
    b = maorl.run(config, **{"seed": 2, "dqn.batch_size": 16}, out=tmp_path / "b")
    assert a["state_hash"] == b["state_hash"] == printed["state_hash"]


def test_resume_from_python_ends_at_the_uninterrupted_cli_hash(tmp_path):
    printed = cli_values(cli("run", "--env", "v1", "--agent", "offline", "--episodes", 3, "--seed", 1,
                             "--snapshot-every", 150, "--out", tmp_path / "full").stdout)
    snaps = sorted(os.listdir(tmp_path / "full" / "snapshots"))
    assert len(snaps) >= 2
    middle = os.path.join(tmp_path, "full", "snapshots", snaps[0])
    mid = maorl.read_snapshot(middle)
    assert 0 < mid["step"] < maorl.read_snapshot(final_snapshot(tmp_path / "full"))["step"]
    summary = maorl.resume(middle, out=tmp_path / "resumed")
    assert summary["state_hash"] == printed["state_hash"]
    assert maorl.read_snapshot(final_snapshot(tmp_path / "resumed"))["state_hash"] == int(printed["state_hash"], 16)


def test_keyboard_interrupt_stops_after_a_step_and_leaves_a_resumable_snapshot(tmp_path):
    # A real SIGINT while the engine runs without the GIL (sent by a timer
    # thread, which can run because the GIL is released).
    run_dir = tmp_path / "run"
    script = textwrap.dedent("""
        import os, signal, sys, threading, maorl
        threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        try:
            maorl.run(env="v1", agent="online", episodes=100000, seed=0, snapshot_every=500, out=sys.argv[1])
        except KeyboardInterrupt as e:
            print("interrupted", getattr(e, "__notes__", [""])[0])
            sys.exit(0)
        print("finished")
        sys.exit(1)
    """)
    env = dict(os.environ)
    result = subprocess.run([sys.executable, "-c", script, str(run_dir)], capture_output=True, text=True, timeout=120,
                            env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith("interrupted") and "last snapshot" in result.stdout
    assert not os.path.exists(run_dir / "summary.json")
    last = final_snapshot(run_dir)
    assert last in result.stdout
    snap = maorl.read_snapshot(last)
    assert snap["step"] > 0
    # every snapshot, the stop one included, replays from the seed
    assert maorl.verify(run_dir) is True


def test_config_reference_lists_every_key():
    text = maorl.config_reference()
    assert text.startswith("| key |")
    for key in ("run.env", "dqn.lr", "align.lengthscale", "sngp.features"):
        assert "`%s`" % key in text
    assert text == cli("config", "--reference").stdout


def test_read_snapshot_of_a_gradalign_run_has_priorities_and_the_sngp_covariance(tmp_path):
    # a short model fit (sngp.epochs = 5) keeps this quick; the CLI gives the same hash
    printed = cli_values(cli("run", "--env", "v1", "--agent", "gradalign", "--episodes", 1, "--set", "sngp.epochs=5",
                             "--out", tmp_path / "cli").stdout)
    summary = maorl.run(env="v1", agent="gradalign", episodes=1, sngp_epochs=5, out=tmp_path / "py")
    assert summary["state_hash"] == printed["state_hash"]
    snap = maorl.read_snapshot(final_snapshot(tmp_path / "py"))
    assert snap["state_hash"] == int(printed["state_hash"], 16)
    assert {"MaorlState", "SngpDynamics", "AlignState"} <= set(snap["sections"])
    p = snap["p"]
    assert p.dtype == np.float64 and not p.flags.owndata and p.min() >= 0.0 and p.sum() > 0.0
    packed = snap["sngp_covariance_packed"]
    cov = snap["sngp_covariance"]
    d = cov.shape[0]
    assert cov.shape == (d, d) and packed.size == d * (d + 1) // 2 and not packed.flags.owndata
    assert np.array_equal(cov, cov.T)
    assert cov[1, 0] == packed[1] and cov[1, 1] == packed[2] and cov[d - 1, d - 1] == packed[-1]


def test_runs_from_two_threads_give_the_single_run_hash(tmp_path):
    import threading
    printed = cli_values(cli("run", "--env", "v1", "--agent", "online", "--episodes", 3, "--seed", 4,
                             "--out", tmp_path / "cli").stdout)
    results = {}

    def work(name):
        results[name] = maorl.run(env="v1", agent="online", episodes=3, seed=4, out=tmp_path / name)["state_hash"]

    threads = [threading.Thread(target=work, args=(n,)) for n in ("t1", "t2")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == {"t1": printed["state_hash"], "t2": printed["state_hash"]}
