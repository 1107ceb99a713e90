"""Fixtures for the end-to-end tests: a real quadmanip-server on a loopback port."""

import pytest
from server_process import Server


@pytest.fixture
def server():
    s = Server()
    yield s
    s.terminate()


@pytest.fixture
def make_server():
    started = []

    def make(*args, **kw):
        s = Server(*args, **kw)
        started.append(s)
        return s

    yield make
    for s in started:
        s.terminate()
