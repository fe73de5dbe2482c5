"""`cmake --install` puts the package under PREFIX/lib/python3.X/site-packages
(PANCONVERT_PYTHON_INSTALL_DIR), importable from there alone."""
import os
import subprocess
import sys

import pytest


def test_installed_package_imports_from_the_prefix(tmp_path):
    build, cmake = os.environ.get("PANCONVERT_BUILD_DIR"), os.environ.get("PANCONVERT_CMAKE")
    if not build or not cmake:
        pytest.skip("PANCONVERT_BUILD_DIR / PANCONVERT_CMAKE not set (run through ctest)")
    prefix = tmp_path / "prefix"
    subprocess.run([cmake, "--install", build, "--prefix", str(prefix)], check=True,
                   capture_output=True, timeout=120)
    site = prefix / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / "site-packages"
    assert (site / "panconvert" / "__init__.py").is_file()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    code = ("import panconvert; print(panconvert.__file__); "
            "print(len(panconvert.datasets()))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, cwd=str(tmp_path), timeout=60)
    assert done.returncode == 0, done.stderr
    path, count = done.stdout.split()
    assert path.startswith(str(site)) and int(count) >= 20
