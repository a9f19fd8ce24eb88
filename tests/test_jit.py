"""The compiled kernels' cache folder and the first-run warm-up (issue 15)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fishmocap import _jit


@pytest.fixture(autouse=True)
def _keep_numba_config(monkeypatch):
    """configure_cache also sets numba's already-read config: put it back after each test
    (kernel modules imported later would otherwise cache in a test's folder)."""
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)


def test_read_only_package_caches_in_the_user_cache_folder(tmp_path, monkeypatch):
    pkg = tmp_path / "site-packages" / "fishmocap"
    real = _jit._writable
    monkeypatch.setattr(_jit, "_writable", lambda p: not str(p).startswith(str(pkg)) and real(p))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(_jit.sys, "platform", "linux")
    got = _jit.configure_cache(pkg)
    assert got == str(tmp_path / "cache" / "fishmocap" / "numba") == os.environ["NUMBA_CACHE_DIR"]
    assert Path(got).is_dir()
    # a user's own setting is left alone; a writable package keeps numba's in-tree cache
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert _jit.configure_cache(pkg) is None and os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert _jit.configure_cache(tmp_path / "writable") is None and "NUMBA_CACHE_DIR" not in os.environ


def test_nothing_writable_falls_back_to_a_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(_jit, "_writable", lambda p: str(p).startswith(str(tmp_path / "tmp")))
    monkeypatch.setattr(_jit.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    got = _jit.configure_cache(tmp_path / "ro")
    assert got is not None and got.startswith(str(tmp_path / "tmp")) and "fishmocap-numba" in got


def test_first_run_says_it_compiles_then_never_again(tmp_path, monkeypatch, capsys):
    from fishmocap.capture.pipeline import CaptureParams

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    calls: list[str] = []
    monkeypatch.setattr(_jit, "_warm_capture", lambda params, parallel: calls.append("capture"))
    monkeypatch.setattr(_jit, "_warm_retarget", lambda deform: calls.append(deform))
    monkeypatch.setattr(_jit, "_WARMED", set())
    assert _jit.warm_up(CaptureParams(), deform="rigid") is True
    err = capsys.readouterr().err
    assert "compiling kernels, first run only" in err and str(tmp_path) in err
    assert calls == ["capture", "rigid"]
    assert _jit.warm_up(CaptureParams(), deform="rigid") is False  # done in this process
    assert calls == ["capture", "rigid"]
    monkeypatch.setattr(_jit, "_WARMED", set())  # a new process: the stamp says it is cached
    assert _jit.warm_up(CaptureParams(), deform="rigid") is False
    assert calls == ["capture", "rigid", "capture", "rigid"]  # loaded, before frame 1
    assert "compiling" not in capsys.readouterr().err
    # another background method compiles other kernels: a first run for those
    assert _jit.warm_up(CaptureParams(background="vibe")) is True


@pytest.mark.parametrize("deform", ["rigid"])
def test_warm_up_runs_the_real_kernels(deform, monkeypatch):
    from fishmocap.capture.pipeline import CaptureParams

    monkeypatch.setattr(_jit, "_WARMED", set())
    _jit.warm_up(CaptureParams(), deform=deform, progress=False, parallel=False)
