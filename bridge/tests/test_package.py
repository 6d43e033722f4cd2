"""`pip install ./bridge` into a fresh venv gives a working package: flexbridge with its compiled
core (an abi3 wheel, one build for CPython 3.9 and later), from which the README's example flies
outside the source tree."""

import os
import subprocess
import sys
import venv

from conftest import HANG_S, ROOT


def test_pip_install_of_the_bridge_builds_the_core_and_the_example_flies(tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = str(env_dir / "bin" / "python")
    # Nothing of the source tree on the path: what runs is what pip installed.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([python, "-m", "pip", "install", "-q", os.path.join(ROOT, "bridge")], check=True, env=env,
                   cwd=tmp_path, timeout=HANG_S)
    where = subprocess.run([python, "-c", "import flexbridge, flexbridge._core as c; "
                            "print(flexbridge.__file__); print(c.__file__); print(c.PROTOCOL_VERSION)"],
                           check=True, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=HANG_S)
    package, core, version = where.stdout.split()
    assert package.startswith(str(env_dir)) and core.startswith(str(env_dir)), where.stdout
    assert core.endswith(".abi3.so")
    from flexbridge import wire
    assert int(version) == wire.VERSION
    wheel = [d for d in os.listdir(env_dir / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}"
                                   / "site-packages") if d.startswith("flexbridge-") and d.endswith(".dist-info")]
    assert len(wheel) == 1
    tags = (env_dir / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" / "site-packages" / wheel[0]
            / "WHEEL").read_text()
    assert "Tag: cp39-abi3-" in tags, tags
    flown = subprocess.run([python, os.path.join(ROOT, "examples", "own_loop.py"), "--seconds", "2", "--out",
                            str(tmp_path)], check=True, env=env, cwd=tmp_path, capture_output=True, text=True,
                           timeout=HANG_S)
    assert "eta1 RMS" in flown.stdout
