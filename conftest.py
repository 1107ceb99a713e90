"""What every test folder shares (env-py/tests, tests, tests/rllib)."""

import os

import pytest

# Keep torch and BLAS from oversubscribing the 2-core CI machine.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_a_temporary_folder(tmp_path_factory):
    """SB3's default logger makes a ``SB3-<date>`` folder in the system's temporary directory
    for every model that learns without one; the tests' go to pytest's own temporary tree."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield
