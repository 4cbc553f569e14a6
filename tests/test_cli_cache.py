"""The command line's persistent compilation cache (morphquad.cli.enable_compilation_cache)."""

from __future__ import annotations

import jax
import pytest

from morphquad.cli import enable_compilation_cache


@pytest.fixture
def restore_cache_config():
    before = jax.config.jax_compilation_cache_dir
    yield
    jax.config.update("jax_compilation_cache_dir", before)


def test_cache_folder_from_the_environment(tmp_path, monkeypatch, restore_cache_config):
    folder = tmp_path / "jax-cache"
    monkeypatch.setenv("MORPHQUAD_CACHE_DIR", str(folder))
    assert enable_compilation_cache() == str(folder)
    assert folder.is_dir()
    assert jax.config.jax_compilation_cache_dir == str(folder)


def test_cache_can_be_switched_off(monkeypatch, restore_cache_config):
    monkeypatch.setenv("MORPHQUAD_CACHE_DIR", "off")
    before = jax.config.jax_compilation_cache_dir
    assert enable_compilation_cache() is None
    assert jax.config.jax_compilation_cache_dir == before
