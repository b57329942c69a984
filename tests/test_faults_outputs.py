"""Output safety: special files and symlinks are never replaced, outputs are checked before
any work, run folders are staged (result last), locked, and cleaned on signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from exo_opt.cli import main
from exo_opt.io import atomic_path, write_json
from exo_opt.output import OutputError, check_output_dir, check_output_file, run_folder

ROOT = Path(__file__).resolve().parents[1]
SEA = ROOT / "problems" / "sea_testbed.toml"


def cli(args, capsys):
    capsys.readouterr()
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_symlink_fifo_and_directory_targets_are_refused_untouched(tmp_path):
    target = tmp_path / "T.csv"
    target.write_text("keep\n")
    link = tmp_path / "L.csv"
    link.symlink_to(target)
    fifo = tmp_path / "F.csv"
    os.mkfifo(fifo)
    for p, kind in ((link, "symbolic link"), (fifo, "FIFO"), (tmp_path, "directory")):
        with pytest.raises(OutputError, match=kind):
            write_json(p, {"a": 1})
    assert link.is_symlink() and target.read_text() == "keep\n"
    assert fifo.is_fifo()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["F.csv", "L.csv", "T.csv"]  # no temp left


@pytest.mark.skipif(not Path("/dev/null").exists(), reason="needs /dev/null")
def test_device_target_is_refused():
    with pytest.raises(OutputError, match="device"):
        with atomic_path("/dev/null"):
            pass
    assert Path("/dev/null").is_char_device()


def test_simulate_refuses_link_fifo_and_empty_before_simulating(tmp_path, capsys):
    (tmp_path / "T.csv").write_text("x\n")
    (tmp_path / "L.csv").symlink_to(tmp_path / "T.csv")
    os.mkfifo(tmp_path / "F.csv")
    for out, msg in ((tmp_path / "L.csv", "symbolic link"), (tmp_path / "F.csv", "FIFO"), ("", "empty path")):
        code, stdout, err = cli(["simulate", str(SEA), "--out", str(out), "--duration", "0.1"], capsys)
        assert code == 2 and msg in err and "wrote" not in stdout
        assert len(err.strip().splitlines()) == 1
    assert (tmp_path / "L.csv").is_symlink() and (tmp_path / "F.csv").is_fifo()


def test_check_json_dash_writes_json_to_stdout(capsys):
    code, stdout, err = cli(["check", str(ROOT / "urdf" / "sea_testbed.urdf"), "--json", "-"], capsys)
    assert code == 0
    report = json.loads(stdout)
    assert "model" in report and "model" in err  # the text report went to stderr


def test_dash_is_refused_where_a_command_does_not_document_it(tmp_path, capsys):
    code, _, err = cli(["simulate", str(SEA), "--out", "-", "--duration", "0.1"], capsys)
    assert code == 2 and "standard output" in err


def test_output_folder_checks(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_dir(f)
    with pytest.raises(OutputError, match="empty"):
        check_output_dir("")
    with pytest.raises(OutputError, match="empty"):
        check_output_file("   ")
    check_output_dir(tmp_path / "new" / "deeper")  # creatable: fine
    check_output_file(tmp_path / "new.csv")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_output_dir(ro)
        with pytest.raises(OutputError, match="not writable"):
            check_output_file(ro / "x.csv")
    finally:
        ro.chmod(0o755)


def test_closed_loop_out_existing_file_fails_before_computing(tmp_path, capsys):
    f = tmp_path / "out"
    f.write_text("not a folder")
    code, stdout, err = cli(["closed-loop", str(ROOT / "problems" / "finger_control.toml"), "--out", str(f),
                             "--no-progress"], capsys)
    assert code == 2 and "not a folder" in err and stdout == ""
    assert f.read_text() == "not a folder"
    code, stdout, err = cli(["calibrate", str(ROOT / "problems" / "finger_calibration.toml"), "--out", "",
                             "--no-progress"], capsys)
    assert code == 2 and "empty path" in err and stdout == ""


def test_run_folder_stages_and_moves_result_last(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "result.json").write_text('{"old": true}')
    (out / "fig.png").write_text("old figure")
    seen = []
    with run_folder(out):
        write_json(out / "result.json", {"new": True})
        with atomic_path(out / "fig.png") as tmp:
            Path(tmp).write_text("new figure")
        # nothing visible before the run ends
        seen.append(((out / "result.json").read_text(), (out / "fig.png").read_text()))
        staging = [p for p in out.iterdir() if p.name.startswith(".staging_")]
        assert len(staging) == 1
    assert seen == [('{"old": true}', "old figure")]
    assert json.loads((out / "result.json").read_text()) == {"new": True}
    assert (out / "fig.png").read_text() == "new figure"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_failed_run_leaves_the_previous_complete_contents(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "result.json").write_text('{"old": true}')
    with pytest.raises(RuntimeError):
        with run_folder(out):
            with atomic_path(out / "fig.png") as tmp:
                Path(tmp).write_text("half")
            raise RuntimeError("solver blew up")
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]
    assert json.loads((out / "result.json").read_text()) == {"old": True}


def test_second_concurrent_run_on_one_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    hold = subprocess.Popen([sys.executable, "-c",
                             "import sys, time; sys.path.insert(0, sys.argv[1])\n"
                             "from exo_opt.output import run_folder\n"
                             "with run_folder(sys.argv[2]):\n"
                             "    print('locked', flush=True); time.sleep(60)\n", str(ROOT), str(out)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert hold.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match="in use by another exo-opt run"):
            with run_folder(out):
                pass
    finally:
        hold.kill()
        hold.wait(10)
    with run_folder(out):  # the kernel released the dead holder's lock; its staging is removed
        pass
    assert [p.name for p in out.iterdir()] == []


def test_sigterm_during_a_run_removes_staged_and_temporary_files(tmp_path):
    out = tmp_path / "run"
    script = (
        "import sys, time; sys.path.insert(0, sys.argv[1])\n"
        "from pathlib import Path\n"
        "from exo_opt.io import atomic_path\n"
        "from exo_opt.output import run_folder, terminate_on_sigterm\n"
        "terminate_on_sigterm()\n"
        "out = Path(sys.argv[2])\n"
        "try:\n"
        "    with run_folder(out):\n"
        "        with atomic_path(out / 'residuals.png') as tmp:\n"
        "            Path(tmp).write_text('x')\n"
        "        with atomic_path(tmp_path / 'side.csv' if False else out.parent / 'rec.csv') as tmp:\n"
        "            print('writing', flush=True); time.sleep(60)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(143)\n")
    script = script.replace("tmp_path / 'side.csv' if False else ", "")
    p = subprocess.Popen([sys.executable, "-c", script, str(ROOT), str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    p.send_signal(signal.SIGTERM)
    assert p.wait(30) == 143
    assert not out.exists()                   # the run made the folder and left it empty
    assert sorted(x.name for x in tmp_path.iterdir()) == []  # no .rec.csv.* temp file


def test_typed_outcome_after_the_result_keeps_it(tmp_path):
    from exo_opt.errors import ExoOptError

    out = tmp_path / "run"
    with pytest.raises(ExoOptError):
        with run_folder(out):
            write_json(out / "result.json", {"status": "infeasible"})
            raise ExoOptError("no variant is feasible")
    assert json.loads((out / "result.json").read_text()) == {"status": "infeasible"}
    with pytest.raises(ExoOptError):
        with run_folder(out):
            with atomic_path(out / "fig.png") as tmp:
                Path(tmp).write_text("x")
            raise ExoOptError("bad data before any result")
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


def test_rejected_problem_leaves_no_folder_it_created(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "no_such_kind"\n')
    out = tmp_path / "new" / "out"
    code, stdout, err = cli(["closed-loop", str(bad), "--out", str(out), "--no-progress"], capsys)
    assert code == 2 and "no_such_kind" in err and stdout == ""
    assert not out.exists()
    kept = tmp_path / "kept"     # a folder that existed before the run stays
    kept.mkdir()
    code, _, _ = cli(["closed-loop", str(bad), "--out", str(kept), "--no-progress"], capsys)
    assert code == 2 and kept.is_dir()
