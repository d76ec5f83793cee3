"""Fixtures of the introspection tests: a throw-away redis-server (warnings are errors: test/unit/conftest.py)."""

import os
import shutil
import socket
import subprocess
import time

import numpy as np
import pytest

SEED = 20261213
REDIS_SERVER = os.environ.get("SMACH_RECOVERY_REDIS_SERVER", "/usr/bin/redis-server")


def pytest_report_header(config):
    return f"introspection tests: numpy seed {SEED}, redis-server {REDIS_SERVER}"


@pytest.fixture
def rng():
    return np.random.default_rng(SEED)


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RedisServer:
    """One local, non-persistent redis-server that a test may kill and restart."""

    def __init__(self, tmpdir):
        exe = REDIS_SERVER if os.path.isabs(REDIS_SERVER) else shutil.which(REDIS_SERVER)
        if not exe or not os.access(exe, os.X_OK):
            pytest.fail(f"redis-server is required for the feature-buffer tests but was not found at "
                        f"{REDIS_SERVER!r} (install Debian's redis-server or set SMACH_RECOVERY_REDIS_SERVER)",
                        pytrace=False)
        self.exe = exe
        self.dir = str(tmpdir)
        self.port = _free_port()
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen(
            [self.exe, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
             "--dir", self.dir, "--loglevel", "warning"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        import redis
        client = redis.Redis(host="127.0.0.1", port=self.port, socket_connect_timeout=0.2)
        deadline = time.monotonic() + 10.0
        while True:
            try:
                if client.ping():
                    client.close()
                    return self
            except redis.exceptions.ConnectionError:
                pass
            if self.proc.poll() is not None:
                err = self.proc.stderr.read().decode(errors="replace")
                pytest.fail(f"redis-server on port {self.port} exited with code {self.proc.returncode}: {err}",
                            pytrace=False)
            if time.monotonic() > deadline:
                pytest.fail(f"redis-server on port {self.port} did not answer PING within 10 s", pytrace=False)
            time.sleep(0.02)

    def kill(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        if self.proc is not None and self.proc.stderr is not None:
            self.proc.stderr.close()
        self.proc = None

    def client(self):
        import redis
        return redis.Redis(host="127.0.0.1", port=self.port, socket_timeout=1.0)


@pytest.fixture
def redis_server(tmp_path):
    server = RedisServer(tmp_path).start()
    try:
        yield server
    finally:
        server.kill()
