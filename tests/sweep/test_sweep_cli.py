import socket
import sys

import pytest
from ray_helpers import need_ray

from armvision.cli import main


def closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed once the socket is


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--seeds", "2", "--methods", "ours,magic"], "unknown method 'magic'"),
        (["--seeds", "2", "--robustness", "fog"], "unknown robustness condition 'fog'"),
        (["--seeds", "2", "--tasks", "5.5"], "unknown task '5.5'"),
        (["--seeds", "2", "--duration", "0"], "--duration must be > 0"),
        (["--seeds", "2", "--duration", "0.001"], "--duration must be at least 0.1 s"),
        (["--seeds", "2", "--address", "nohostport"], "--address 'nohostport'"),
        (["--seeds", "2", "--cpus", "2", "--address", "auto"], "--cpus applies only"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, extra, message):
    out = tmp_path / "sweep"
    code = main(["sweep", "--tasks", "3.1", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_unreachable_address(tmp_path, capsys):
    need_ray()
    out = tmp_path / "sweep"
    address = f"127.0.0.1:{closed_port()}"
    code = main(
        ["sweep", "--tasks", "3.1", "--seeds", "2", "--out", str(out), "--address", address]
    )
    err = capsys.readouterr().err
    assert code == 2 and f"cannot reach a Ray cluster at {address}" in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("module, name", [("ray", "Ray"), ("scipy", "SciPy")])
def test_without_the_extra_it_says_how_to_install_it(tmp_path, capsys, monkeypatch, module, name):
    monkeypatch.setitem(sys.modules, module, None)  # as if the extra were not installed
    out = tmp_path / "sweep"
    code = main(["sweep", "--tasks", "3.1", "--seeds", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "pip install 'armvision[cluster]'" in err, err
    assert f"needs {name}, which is not installed" in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_armvision_imports_no_ray_or_scipy_at_module_level():
    # The extra is optional: ray and scipy are imported only inside the sweep's functions.
    import ast
    from pathlib import Path

    src = Path(__file__).resolve().parents[2] / "src" / "armvision"
    for path in src.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n.split(".")[0] in ("ray", "scipy") for n in names), path


@pytest.mark.parametrize("argv", [["--help"], ["sweep", "--help"]])
def test_help_prints(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 0 and "sweep" in capsys.readouterr().out


class _Server:
    """A TCP server on loopback that answers each connection with ``reply`` (a thread)."""

    def __init__(self, reply, close=False):
        import threading

        self.reply, self.close = reply, close
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.address = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        import contextlib

        with contextlib.suppress(OSError):
            while True:
                connection, _ = self.sock.accept()
                connection.recv(64)
                if self.reply:
                    connection.sendall(self.reply)
                if self.close:
                    connection.close()

    def stop(self):
        self.sock.close()


@pytest.mark.parametrize(
    "reply, close",
    [
        (b"HTTP/1.0 400 Bad Request\r\n\r\n", True),  # a web server on the port
        (b"", True),  # accepts, then hangs up
        (b"\x00\x00\x12\x07", False),  # HTTP/2 but no SETTINGS first
    ],
)
def test_an_address_that_answers_but_is_not_ray_is_refused(tmp_path, capsys, reply, close):
    # Ray itself would retry such a port for about 12 minutes, printing as it goes.
    server = _Server(reply, close)
    try:
        out = tmp_path / "sweep"
        argv = ["sweep", "--tasks", "3.1", "--seeds", "2", "--out", str(out)]
        code = main([*argv, "--address", server.address])
    finally:
        server.stop()
    err = capsys.readouterr().err
    assert code == 2 and "something answers there, but not a Ray cluster" in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_an_http2_server_passes_the_address_check():
    from armvision.sweep.cluster import check_address

    server = _Server(b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")  # an empty SETTINGS frame
    try:
        check_address(server.address)
        check_address(f"ray://{server.address}")
    finally:
        server.stop()


def test_a_bad_plug_in_is_refused_before_ray_starts(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--tasks", "2.1", "--seeds", "1", "--out", str(out)]
    assert main([*argv, "--method", "mine=no_such_module_here:factory"]) == 2
    err = capsys.readouterr().err
    assert "--method mine=no_such_module_here:factory" in err and len(err.splitlines()) == 1
    assert not out.exists()
