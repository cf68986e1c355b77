"""numba's cache folder follows every source file, not only the defining one."""
import os
import subprocess
import sys

from kgvision import _numba_cache


def test_an_edit_of_any_package_file_names_a_new_folder(tmp_path):
    for pkg in ("kgvision", "kgsim", "pipelines"):
        (tmp_path / pkg / "sub").mkdir(parents=True)
        (tmp_path / pkg / "sub" / "k.py").write_text("x = 1\n")
    h0 = _numba_cache.sources_hash(tmp_path)
    assert len(h0) == 16 and h0 == _numba_cache.sources_hash(tmp_path)
    seen = {h0}
    for pkg in ("kgvision", "kgsim", "pipelines"):
        f = tmp_path / pkg / "sub" / "k.py"
        f.write_text("x = 2\n")
        h = _numba_cache.sources_hash(tmp_path)
        assert h not in seen, pkg            # a kernel edited in another package's file
        seen.add(h)
    (tmp_path / "kgsim" / "sub" / "k.py").rename(tmp_path / "kgsim" / "sub" / "k2.py")
    assert _numba_cache.sources_hash(tmp_path) not in seen   # a renamed file too
    (tmp_path / "kgsim" / "notes.txt").write_text("not code")
    h_py = _numba_cache.sources_hash(tmp_path)
    (tmp_path / "kgsim" / "notes.txt").write_text("still not code")
    assert _numba_cache.sources_hash(tmp_path) == h_py


def test_numba_reads_the_folder_of_these_sources_unless_the_user_chose(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = "import kgsim, numba; print(numba.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == str(tmp_path / "kgcal" / "numba" / _numba_cache.sources_hash())
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == str(tmp_path / "mine")
