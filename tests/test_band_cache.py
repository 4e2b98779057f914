"""The persistent cache of band-optimal fits and the fits as plain values.

What is checked against what: the cache location against its specification (environment
variables), cached fits against refits of the same key (bitwise), damaged entries (garbage,
truncated, tampered coefficients, a wrong key, a valid digest on a non-Hurwitz denominator)
against the refit they must fall back to, an unwritable folder against a working fit, and two
processes writing the same entries at once against each other.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import selector.approximants.band as band
from selector.approximants.band import clear_caches, fit_band, fit_counts, fit_weighted, store
from selector.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder of its own, and empty memory caches."""
    monkeypatch.setenv("SELECTOR_CACHE_DIR", str(tmp_path / "c"))
    clear_caches()
    yield tmp_path / "c" / "band-fits"
    clear_caches()


def _same(a, b):
    np.testing.assert_array_equal(a.num, b.num)
    np.testing.assert_array_equal(a.den, b.den)
    assert (a.name, a.error, a.start, a.start_error) == (b.name, b.error, b.start, b.start_error)


def test_location_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("SELECTOR_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert store.cache_dir() == tmp_path / "xdg" / "selector" / "band-fits"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert store.cache_dir() == tmp_path / "home" / ".cache" / "selector" / "band-fits"
    monkeypatch.setenv("SELECTOR_CACHE_DIR", str(tmp_path / "mine"))
    assert store.cache_dir() == tmp_path / "mine" / "band-fits"
    for off in ("off", "OFF", " off "):
        monkeypatch.setenv("SELECTOR_CACHE_DIR", off)
        assert store.cache_dir() is None


def test_the_suite_does_not_use_the_users_cache():
    # tests/conftest.py points the cache at a temporary folder for the whole session
    where = Path(os.environ["SELECTOR_CACHE_DIR"]).resolve()
    assert where.is_relative_to(Path(tempfile.gettempdir()).resolve())
    assert not where.is_relative_to(Path.home() / ".cache")


def test_a_cached_fit_is_read_back_bitwise(cache):
    first = fit_band(1, 3, 4.0)
    made = fit_counts()
    assert made.fitted == 3 and made.from_disk == 0        # B1,3 with B1,2 and B1,1 below it
    files = sorted(cache.glob("*.json"))
    assert len(files) == 3
    assert not list(cache.glob(".tmp-*"))                  # written by rename, nothing left
    clear_caches()
    again = fit_band(1, 3, 4.0)
    assert again is not first and fit_counts() == band.FitCounts(fitted=0, from_disk=1)
    _same(first, again)
    assert again.solves == 0 < first.solves


def test_weighted_fits_are_keyed_by_their_weights(cache):
    w1 = np.linspace(1.0, 0.1, band.WEIGHT_POINTS)
    a = fit_weighted(1, 2, 3.0, w1)
    b = fit_weighted(1, 2, 3.0, w1[::-1])
    assert a.name != b.name and not np.array_equal(a.den, b.den)
    clear_caches()
    _same(fit_weighted(1, 2, 3.0, w1), a)
    _same(fit_weighted(1, 2, 3.0, w1[::-1]), b)
    assert fit_counts().fitted == 0


def _damage(path: Path, how: str):
    text = path.read_text()
    if how == "garbage":
        path.write_bytes(b"\x00\xffnot json")
    elif how == "truncated":
        path.write_text(text[: len(text) // 2])
    elif how == "empty":
        path.write_text("")
    else:
        data = json.loads(text)
        if how == "coefficient":                 # a flipped digit: the digest no longer fits
            data["fit"]["den"][1] *= 1.001
        elif how == "key":                       # another fit's content under this name
            data["key"][3] *= 2
        elif how == "unstable":                  # consistent digest, but not Hurwitz
            data["fit"]["den"] = [1.0, -0.5] + data["fit"]["den"][2:]
            data["digest"] = store._digest(data["key"], data["fit"])
        path.write_text(json.dumps(data))


@pytest.mark.parametrize("how", ["garbage", "truncated", "empty", "coefficient", "key",
                                 "unstable"])
def test_a_damaged_entry_means_a_refit(cache, how):
    good = fit_band(2, 2, 5.0)
    path = store._path(cache, store._key(2, 2, 5.0, None))
    assert path.exists()
    _damage(path, how)
    clear_caches()
    again = fit_band(2, 2, 5.0)
    assert fit_counts().fitted == 1                        # refitted, B1,1 read from disk
    _same(good, again)
    clear_caches()                                         # and the entry is whole again
    _same(good, fit_band(2, 2, 5.0))
    assert fit_counts().fitted == 0


def test_an_unusable_folder_only_costs_time(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("SELECTOR_CACHE_DIR", str(blocker))
    clear_caches()
    fit = fit_band(1, 1, 2.0)
    assert not store.save(fit)                             # cannot write: no error
    assert store.load(1, 1, 2.0) is None
    monkeypatch.setenv("SELECTOR_CACHE_DIR", "off")
    clear_caches()
    _same(fit, fit_band(1, 1, 2.0))
    assert fit_counts().fitted == 1 and not store.save(fit)
    clear_caches()


def test_clear_caches_on_disk(cache):
    fit_band(1, 2, 2.0)
    assert list(cache.glob("*.json"))
    clear_caches(disk=True)
    assert not list(cache.glob("*.json"))


_WORKER = """
import sys
from selector.approximants.band import fit_band
for n in range(1, 5):
    for m in sorted({0, n - 1, n}):
        f = fit_band(m, n, 7.0)
        print(f.name, repr(float(f.error)), *map(repr, f.den.tolist()))
"""


def test_two_processes_share_one_cache(tmp_path):
    env = dict(os.environ, SELECTOR_CACHE_DIR=str(tmp_path / "shared"))
    procs = [subprocess.Popen([sys.executable, "-c", _WORKER], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    assert outs[0][0] == outs[1][0] and outs[0][0].count("\n") == 11
    folder = tmp_path / "shared" / "band-fits"
    assert len(list(folder.glob("*.json"))) == 11 and not list(folder.glob(".tmp-*"))
    # every entry is valid and equal to what this process fits without any cache
    env["SELECTOR_CACHE_DIR"] = "off"
    fresh = subprocess.run([sys.executable, "-c", _WORKER], cwd=ROOT, env=env, timeout=300,
                           capture_output=True, text=True, check=True)
    assert fresh.stdout == outs[0][0]


def test_fits_are_values_not_a_registry():
    assert not hasattr(band, "weighted_by_name")
    assert not hasattr(fit_band, "cache_clear")
    from selector.approximants import approximant
    with pytest.raises(InputError) as exc:
        approximant("Bw1,2@3#abcdef")
    msg = str(exc.value)
    assert "\n" not in msg and "coefficients" in msg and "lock" in msg
