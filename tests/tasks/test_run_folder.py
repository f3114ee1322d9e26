"""The --out folder as users meet it: killed runs, two runs at once, reruns, --record.

Each case ends with one line and an exit code, and leaves nothing half-written behind.
The waits here only catch a hang; nothing is timed.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from armvision.cli import main
from armvision.tasks.run_folder import MARKER, leftovers

HANG_S = 120  # generous: only catches a hang


def _python(script: str, *args: str) -> subprocess.Popen:
    """``script`` in a fresh interpreter, as a user's process."""
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(path: Path, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + HANG_S
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "hung"
        time.sleep(0.02)


def _all_files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


def _assert_complete_report(out: Path, tasks: list[str]) -> None:
    assert not leftovers(out), leftovers(out)
    assert not [p for p in out.rglob("*.tmp")]
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary["tasks"]) == sorted(tasks)
    for task in tasks:
        json.loads((out / task / "metrics.json").read_text())
    assert (out / MARKER).is_file()
    assert (out / "report.html").read_text().rstrip().endswith("</html>")


# A run of task 3.1 (under a second) that SIGKILLs itself in its final writes: after
# staging `after` files, or after renaming `after` of them into place.
_KILLED = """
    import os, signal, sys
    from armvision.io import AtomicWriter
    from armvision.cli import main

    phase, after = sys.argv[2], int(sys.argv[3])
    count = [0]
    if phase == "staging":
        original = AtomicWriter.write_bytes

        def write_bytes(self, name, data):
            if count[0] == after:
                os.kill(os.getpid(), signal.SIGKILL)
            count[0] += 1
            return original(self, name, data)

        AtomicWriter.write_bytes = write_bytes
    else:
        original_replace = os.replace

        def replace(src, dst):
            if count[0] == after:
                os.kill(os.getpid(), signal.SIGKILL)
            count[0] += 1
            return original_replace(src, dst)

        os.replace = replace
    main(["run", "--tasks", "3.1", "--out", sys.argv[1], "--quiet", "--jobs", "1"])
"""


@pytest.mark.slow
@pytest.mark.parametrize("phase, after", [("staging", 3), ("commit", 0), ("commit", 4)])
@pytest.mark.parametrize("previous", [False, True], ids=["fresh", "over-a-report"])
def test_a_run_killed_in_its_final_writes_then_a_clean_rerun(tmp_path, phase, after, previous):
    out = tmp_path / "results"
    if previous:
        assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet"]) == 0
    killed = _python(_KILLED, str(out), phase, str(after))
    killed.communicate(timeout=HANG_S)
    assert killed.returncode == -signal.SIGKILL
    assert leftovers(out), "the kill should have left temporary files"
    # The next run recognises the folder, cleans the leftovers and writes a whole report.
    assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet"]) == 0
    _assert_complete_report(out, ["3.1"])


@pytest.mark.slow
def test_leftovers_go_even_with_force_and_the_users_files_stay(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    (out / ".thesis.tex.swp").write_text("vim's")
    killed = _python(_KILLED.replace('"--quiet"', '"--quiet", "--force"'), str(out), "staging", "2")
    killed.communicate(timeout=HANG_S)
    assert killed.returncode == -signal.SIGKILL and leftovers(out)
    assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet", "--force"]) == 0
    _assert_complete_report(out, ["3.1"])
    assert (out / "thesis.tex").read_text() == "precious"
    assert (out / ".thesis.tex.swp").read_text() == "vim's"


# A run whose task waits (after telling the test it started) until the test lets it go.
_HELD = """
    import sys, time
    from pathlib import Path
    from armvision.cli import main
    from armvision.tasks import runner
    from armvision.tasks.fk_table import run_fk_table

    started, go = Path(sys.argv[2]), Path(sys.argv[3])

    def held(ctx):
        started.touch()
        while not go.exists():
            time.sleep(0.02)
        return run_fk_table(ctx)

    runner.TASKS["3.1"] = held
    sys.exit(main(["run", "--tasks", "3.1", "--out", sys.argv[1], "--quiet", "--jobs", "1"]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("previous", [False, True], ids=["fresh", "over-a-report"])
def test_two_runs_into_one_folder_at_once(tmp_path, capsys, previous):
    out = tmp_path / "results"
    if previous:
        assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet"]) == 0
    before = _all_files(out) if previous else set()
    started, go = tmp_path / "started", tmp_path / "go"
    first = _python(_HELD, str(out), str(started), str(go))
    try:
        _wait_for(started, first)
        # The first holds the folder: the second is refused at once and touches nothing.
        assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet", "--force"]) == 2
        err = capsys.readouterr().err.strip()
        assert "another armvision run is writing to" in err and len(err.splitlines()) == 1
        assert _all_files(out) == before
    finally:
        go.touch()
        _, first_err = first.communicate(timeout=HANG_S)
    assert first.returncode == 0, first_err
    _assert_complete_report(out, ["3.1"])
    # Once it is done, the folder is free again.
    assert main(["run", "--tasks", "3.1", "--out", str(out), "--quiet"]) == 0


@pytest.mark.slow
def test_a_rerun_with_fewer_tasks_leaves_no_old_task_behind(tmp_path):
    out = tmp_path / "results"
    args = ["run", "--out", str(out), "--quiet", "--duration", "0.2"]
    assert main([*args, "--tasks", "3.1,2.1"]) == 0
    assert (out / "2.1" / "metrics.json").is_file() and (out / "annotated.gif").is_file()
    (out / "notes.txt").write_text("mine")  # a file of the user's beside the report stays
    assert main([*args, "--tasks", "3.1"]) == 0
    _assert_complete_report(out, ["3.1"])
    assert not (out / "2.1").exists() and not (out / "annotated.gif").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert "Task 2.1" not in (out / "report.md").read_text()


# A run whose task waits forever (after telling the test it started): SIGTERM ends it.
_FOREVER = """
    import sys, time
    from pathlib import Path
    from armvision.cli import main
    from armvision.tasks import runner

    def forever(ctx):
        Path(sys.argv[2]).touch()
        while True:
            time.sleep(0.02)

    runner.TASKS["3.1"] = forever
    sys.exit(main(["run", "--tasks", "3.1", "--out", sys.argv[1], "--quiet", "--jobs", "1"]))
"""


def test_sigterm_ends_a_run_like_ctrl_c(tmp_path):
    out, started = tmp_path / "never", tmp_path / "started"
    process = _python(_FOREVER, str(out), str(started))
    _wait_for(started, process)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=HANG_S)
    assert process.returncode == 143
    assert err.strip() == "armvision run: terminated; nothing was written"
    assert not out.exists()


@pytest.mark.slow
def test_sigterm_stops_the_worker_processes_too(tmp_path):
    out = tmp_path / "never"
    process = subprocess.Popen(
        [sys.executable, "-m", "armvision", "run", "--tasks", "2.1,2.2", "--jobs", "2"]
        + ["--duration", "60", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    # The workers' progress bars show that the tasks are running.
    assert process.stderr is not None
    first = process.stderr.read(1)
    assert first, "the run ended before it showed progress"
    process.send_signal(signal.SIGTERM)
    _, rest = process.communicate(timeout=HANG_S)
    assert process.returncode == 143
    last = rest.decode().strip().splitlines()[-1]
    assert last == "armvision run: terminated; nothing was written"
    assert "Traceback" not in rest.decode()
    assert not out.exists()


def test_record_to_a_file_that_cannot_be_replaced_is_refused_before_the_run(tmp_path, capsys):
    bag = tmp_path / "old.bag"
    bag.write_bytes(b"an old recording")
    if subprocess.run(["chattr", "+i", str(bag)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here (needs root on ext4 or similar)")
    try:
        out = tmp_path / "results"
        args = ["run", "--tasks", "2.1", "--duration", "0.2", "--out", str(out), "--quiet"]
        assert main([*args, "--record", str(bag)]) == 2
        err = capsys.readouterr().err.strip()
        assert f"--record {bag}: cannot replace it" in err and len(err.splitlines()) == 1
        assert not out.exists()
        assert bag.read_bytes() == b"an old recording"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["old.bag"]
    finally:
        subprocess.run(["chattr", "-i", str(bag)], check=True)


@pytest.mark.slow
def test_record_that_fails_after_the_run_writes_nothing(tmp_path, monkeypatch, capsys):
    # The last line of defence: the bag cannot be put in place after the task ran.
    from armvision.tasks import runner

    bag = tmp_path / "run.bag"
    real_replace = os.replace

    def refusing(src, dst):
        if Path(dst) == bag:
            raise PermissionError(13, "Permission denied")
        return real_replace(src, dst)

    monkeypatch.setattr(runner.os, "replace", refusing)
    out = tmp_path / "results"
    args = ["run", "--tasks", "2.1", "--duration", "0.2", "--out", str(out), "--quiet"]
    assert main([*args, "--record", str(bag), "--jobs", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot be written (Permission denied)" in err and len(err.splitlines()) == 1
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == []
