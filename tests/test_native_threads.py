from __future__ import annotations

import pytest

from companion.native_threads import NATIVE_THREAD_VARIABLES, limit_native_threads


def test_every_pool_gets_one_thread_unless_the_user_chose(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in NATIVE_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    limit_native_threads()
    import os

    assert os.environ["OMP_NUM_THREADS"] == "3"
    assert all(os.environ[n] == "1" for n in NATIVE_THREAD_VARIABLES if n != "OMP_NUM_THREADS")
