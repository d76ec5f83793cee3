"""The top-level CLI: dispatch, lazy imports, and the batch-simulator commands end to end."""

import json
import os
import subprocess
import sys

import pytest

from smach_recovery.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run_cli(*args, python=sys.executable):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "src"))
    return subprocess.run([python, "-m", "smach_recovery", *args], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300)


def test_help_lists_every_command():
    out = run_cli("--help")
    assert out.returncode == 0
    for cmd in ("hmm", "skills", "sim", "graph"):
        assert cmd in out.stdout


def test_unknown_command_exits_2():
    out = run_cli("fly")
    assert out.returncode == 2
    assert "unknown command 'fly'" in out.stderr


def test_hmm_needs_neither_smach_nor_ros():
    code = ("import sys; sys.argv=['x','hmm','--help'];"
            "import smach_recovery.cli as c\n"
            "try:\n    c.main(['hmm', '--help'])\nexcept SystemExit: pass\n"
            "bad = [m for m in ('smach', 'rospy', 'movement_primitives') if m in sys.modules]\n"
            "print('loaded:', bad); sys.exit(1 if bad else 0)")
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "src"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stdout + out.stderr


def test_graph_show_and_validate(capsys, tmp_path):
    assert main(["graph", "show"]) == 0
    assert "[5] place" in capsys.readouterr().out
    assert main(["graph", "validate", "--skills", str(tmp_path / "none")]) == 2
    assert "no skill library" in capsys.readouterr().err


def test_graph_show_prints_and_draws_a_learned_graph(capsys, tmp_path):
    from smach_recovery.task.kitting import kitting_graph
    from smach_recovery.task.store import GraphStore

    store = GraphStore(tmp_path / "learned")
    g = kitting_graph()
    g.add_adaptive("move_to_box", "WC", "nominal_node_4_anomaly_type_WC", [0, 0, 0.05, 1, 0, 0, 0])
    store.save(g, note="learned nominal_node_4_anomaly_type_WC")
    dot = tmp_path / "graph.dot"
    assert main(["graph", "show", "--store", str(store.path), "--picture", str(dot)]) == 0
    out = capsys.readouterr().out
    assert "revision 1" in out and "[6] nominal_node_4_anomaly_type_WC adaptive" in out and "1 adaptive" in out
    text = dot.read_text()
    assert '"move_to_box" -> "nominal_node_4_anomaly_type_WC" [style=dashed' in text
    assert "milestone 3: move to box" in text
    png = tmp_path / "graph.png"
    assert main(["graph", "show", "--store", str(store.path), "--picture", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"            # graphviz drew it
    assert main(["graph", "show", "--store", str(tmp_path / "empty")]) == 2
    assert "no learned graph" in capsys.readouterr().err
    assert main(["graph", "show", "--picture", str(tmp_path / "g.gif")]) == 2
    assert "format must be one of" in capsys.readouterr().err


def test_batch_teach_then_trial_packs_objects(tmp_path):
    skills = tmp_path / "skills"
    out = run_cli("sim", "teach", "--seed", "2", "--out", str(skills))
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("learned ") == 5
    assert run_cli("skills", "check", str(skills)).returncode == 0
    summary = tmp_path / "trial.json"
    out = run_cli("sim", "trial", "--seed", "5", "--skills", str(skills), "--objects", "2", "--out", str(summary))
    assert out.returncode == 0, out.stdout + out.stderr
    data = json.loads(summary.read_text())
    assert data["objects_packed"] == 2
    assert len(data["world"]["objects_in_box"]) == 2        # ground truth, not the task's belief
    # the speed is a measurement (README "Measured", sim/benchmark.py), not a test: a loaded
    # machine makes any wall-clock bound flaky; the summary must still report it
    assert data["speedup"] > 0 and data["sim_seconds"] > 0


def test_trial_with_a_broken_skill_library_names_the_file(tmp_path):
    skills = tmp_path / "skills"
    assert run_cli("sim", "teach", "--out", str(skills)).returncode == 0
    with open(skills / "place.npz", "r+b") as handle:
        handle.seek(100)
        handle.write(b"\x00garbage\x00")
    out = run_cli("sim", "trial", "--skills", str(skills), "--objects", "1")
    assert out.returncode == 2
    assert "place.npz" in out.stderr
