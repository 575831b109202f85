"""The tune command (console/runs/tune.py): search spaces refused before anything starts, a real small
tune on an embedded Ray and on a local Ray cluster started with ``ray start --head``, Ctrl-C
keeping the finished trials, and the best parameter file read back by ``run --params``."""
from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from console.cli import main
from console.runtime.params_file import load_params_file
from console.tasks.presets import load_preset
from console.runs.tune_space import default_space, parse_param

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           TACTILE_CONTROL_RT="0", RAY_USAGE_STATS_ENABLED="0")
ENV.pop("RAY_ADDRESS", None)
SMALL = ["--task", "edge-servo", "--param", "kp_alpha=0.05:1:log", "--param", "ki_alpha=0:3", "--seeds", "0",
         "--duration", "4"]


def _cli(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "console", *args], cwd=ROOT, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


# -- refused before anything starts -------------------------------------------------------------
@pytest.mark.parametrize("param, words", [
    ("nonsense=0:1", ["nonsense", "unknown", "kp_alpha"]),
    ("kp_alpha=0.5:0.1", ["kp_alpha", "[0.02, 1.5]"]),
    ("kp_alpha=0.5:0.5", ["kp_alpha", "[0.02, 1.5]"]),
    ("kp_alpha=0.01:0.5", ["kp_alpha", "outside", "[0.02, 1.5]"]),
    ("stiffness_n_m=500:9000", ["stiffness_n_m", "[300, 3000] N/m"]),
    ("kp.w_z=0:9", ["kp.w_z", "[0, 5]"]),
    ("kp_alpha=abc:1", ["kp_alpha", "not a number"]),
])
def test_bad_param_exits_2_naming_it(param, words, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["tune", "--task", "edge-servo", "--param", param, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert not out.exists()  # nothing started, nothing written
    assert "ray" not in sys.modules or not __import__("ray").is_initialized()


def test_bad_objective_and_seeds_refused(tmp_path, capsys):
    assert main(["tune", "--objective", "speed", "--out", str(tmp_path / "o")]) == 2
    assert "settle_time_s" in capsys.readouterr().err
    assert main(["tune", "--seeds", "0,x", "--out", str(tmp_path / "o")]) == 2
    assert main(["tune", "--seeds", "0,1", "--holdout-seeds", "1,5", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_spaces():
    pre = load_preset("edge-servo")
    names = [s.name for s in default_space(pre)]
    assert names == [n for n, p in pre.params.items() if p.tunable] and len(names) >= 3
    s = parse_param("kp_alpha=0.1:0.4:4", pre, grid=True)
    assert s.values == pytest.approx((0.1, 0.2, 0.3, 0.4))
    s = parse_param("kp_alpha=0.1:1:3:log", pre, grid=True)
    assert s.values == pytest.approx((0.1, 10 ** -0.5, 1.0)) and s.log
    s = parse_param("kp_alpha=0.1,0.3", pre)
    assert s.values == (0.1, 0.3)
    s = parse_param("k_trans=500:2000", pre)
    assert (s.lo, s.hi, s.declared) == (500.0, 2000.0, (50.0, 5000.0))
    with pytest.raises(ValueError, match="log range needs LO > 0"):
        parse_param("ki_alpha=0:1:log", pre)


def test_failed_run_is_not_a_number():
    """A run too short to settle is a failed trial with its reason, not a number."""
    from console.cli import backend_factory
    from console.runs.tune import evaluate

    res = evaluate("edge-servo", {"kp_alpha": 0.2}, [0], 2.4, "settle_time_s", backend_factory("sim"))
    assert res["failed"] and res["objective"] is None and "never settled" in res["reason"]


def test_best_file_round_trip(tmp_path):
    """best.toml: [task] with the tuned task parameters, [gains] and [impedance] they give, plus the
    console parameters; load_params_file reads it back unchanged."""
    from console.runtime.params_file import dump_params
    from console.runs.tune import TuneSpec
    from console.runs.tune_report import best_params

    pre = load_preset("edge-servo")
    space = [parse_param("kp_alpha=0.05:1", pre), parse_param("stiffness_n_m=300:3000", pre),
             parse_param("ki.z=0:20", pre)]
    spec = TuneSpec("edge-servo", space, out=tmp_path)
    p = best_params(spec, {"kp_alpha": 0.37, "stiffness_n_m": 1800.0, "ki.z": 9.5})
    f = tmp_path / "best.toml"
    f.write_text(dump_params(p))
    back = load_params_file(f)
    assert back["task"] == {"kp_alpha": 0.37, "stiffness_n_m": 1800.0}
    assert back["gains"]["kp"][5] == 0.37 and back["gains"]["ki"][2] == 9.5
    assert back["impedance"]["k_trans"] == 1800.0


# -- real tunes ---------------------------------------------------------------------------------
def _check_out(out: Path, n: int, names: list[str]) -> dict:
    for f in ("trials.csv", "trials.json", "map.png", "best.toml", "summary.md", "progress.json"):
        assert (out / f).exists(), f
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == n
    assert all(set(names) <= set(r) for r in rows)
    doc = json.loads((out / "trials.json").read_text())
    assert len(doc["trials"]) == n and doc["best"] is not None
    ok = [t for t in doc["trials"] if not t["failed"]]
    assert ok and min(t["objective"] for t in ok) == doc["best"]["objective"]
    for t in doc["trials"]:
        assert (t["objective"] is None) == t["failed"]
        assert len(t["runs"]) == len(doc["seeds"])
    assert json.loads((out / "progress.json").read_text())["done"] == n
    return doc


def _round_trip(out: Path, doc: dict, tmp: Path) -> None:
    """run --params best.toml reproduces the best trial's figure on the same seed."""
    best = load_params_file(out / "best.toml")
    for k, v in doc["best"]["values"].items():
        if k in best["task"]:
            assert best["task"][k] == pytest.approx(v)
    m = tmp / "m.json"
    r = _cli("run", "--task", doc["task"], "--params", str(out / "best.toml"), "--duration", str(doc["duration_s"]),
             "--seed", str(doc["seeds"][0]), "--metrics", str(m), timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(m.read_text())
    assert got["settle_time_s"] == pytest.approx(doc["best"]["runs"][0]["settle_time_s"], abs=1e-9)


@pytest.mark.slow
def test_tune_embedded_ray(tmp_path):
    out = tmp_path / "out"
    r = _cli("tune", *SMALL, "--trials", "8", "--holdout-seeds", "1", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "8/8 trials done" in r.stdout and "ETA" in r.stdout and "best settle_time_s" in r.stdout
    doc = _check_out(out, 8, ["kp_alpha", "ki_alpha"])
    assert doc["address"] is None and doc["holdout"]["best"]["runs"][0]["seed"] == 1
    assert "held-out seed" in (out / "summary.md").read_text()
    # the defaults are the first point the search evaluates
    assert any(t["values"] == {"kp_alpha": 0.2, "ki_alpha": 0.5} for t in doc["trials"])
    _round_trip(out, doc, tmp_path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pids_of(tag: str) -> set[int]:
    """The processes whose command line names ``tag`` (the cluster's own temp dir), and their children."""
    procs: dict[int, tuple[str, int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state, ppid = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[:2]
            ppid = int(ppid)
            if state == "Z":  # stopped, waiting to be reaped by its parent (init): not running
                continue
        except (OSError, ValueError, IndexError):
            continue
        procs[int(d)] = (cmd, ppid)
    out = {p for p, (c, _) in procs.items() if tag in c and p != os.getpid()}
    grew = True
    while grew:
        grew = False
        for p, (_, pp) in procs.items():
            if pp in out and p not in out:
                out.add(p)
                grew = True
    return out


def _stop_cluster(tag: str) -> None:
    """Stop the cluster this test started, by its processes' ids (never `ray stop`, which stops
    every Ray on the machine): SIGTERM to every process of the cluster, again for any that a
    dying raylet spawned meanwhile, SIGKILL to what is left after 10 s; waits up to 30 s."""
    deadline = time.monotonic() + 30
    t_kill = time.monotonic() + 10
    while time.monotonic() < deadline:
        pids = _pids_of(tag)
        if not pids:
            return
        sig = signal.SIGKILL if time.monotonic() > t_kill else signal.SIGTERM
        for p in pids:
            try:
                os.kill(p, sig)
            except ProcessLookupError:
                pass
        time.sleep(0.5)


@pytest.mark.slow
def test_tune_on_a_local_ray_cluster(tmp_path):
    port = _free_port()
    tmp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths live under it
    ray = str(Path(PY).parent / "ray")
    start = subprocess.run([ray, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                            f"--temp-dir={tmp}", "--num-cpus=2", "--include-dashboard=false",
                            "--object-store-memory=100000000", "--disable-usage-stats"],
                           env=ENV, capture_output=True, text=True, timeout=180)
    try:
        assert start.returncode == 0, start.stdout + start.stderr
        out = tmp_path / "out"
        r = _cli("tune", *SMALL[:2], "--grid", "--param", "kp_alpha=0.1,0.2,0.3,0.4", "--param", "ki_alpha=0.5:1:2",
                 "--seeds", "0", "--duration", "4", "--holdout-seeds", "none", "--address", f"127.0.0.1:{port}",
                 "--out", str(out))
        assert r.returncode == 0, r.stdout + r.stderr
        assert "the Ray cluster at 127.0.0.1" in r.stdout
        doc = _check_out(out, 8, ["kp_alpha", "ki_alpha"])
        assert doc["address"] == f"127.0.0.1:{port}" and doc["search"] == "grid"
        grid = {(t["values"]["kp_alpha"], t["values"]["ki_alpha"]) for t in doc["trials"]}
        assert grid == {(a, b) for a in (0.1, 0.2, 0.3, 0.4) for b in (0.5, 1.0)}
        assert len({t["pid"] for t in doc["trials"]}) >= 1
        _round_trip(out, doc, tmp_path)
    finally:
        _stop_cluster(tmp)
    assert not _pids_of(tmp)


@pytest.mark.slow
def test_ctrl_c_keeps_finished_trials(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([PY, "-m", "console", "tune", *SMALL, "--trials", "60", "--out", str(out)], cwd=ROOT,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        jsonl = out / "trials.jsonl"
        while time.monotonic() < deadline and proc.poll() is None:
            if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 3:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted after" in stdout
    done = len(jsonl.read_text().splitlines())
    assert 3 <= done < 60
    assert len(list(csv.DictReader((out / "trials.csv").open()))) == done
    assert json.loads((out / "progress.json").read_text())["state"] == "interrupted"
    assert (out / "best.toml").exists() and (out / "map.png").exists()
