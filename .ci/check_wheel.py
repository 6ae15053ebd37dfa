"""Check that a built lrmpc wheel works outside the repository.

    python .ci/check_wheel.py dist/lrmpc-0.1.0-py3-none-any.whl

1. The wheel holds the package data a user needs: the shipped models (PENN, AttnRNN and their
   cards); no tests, benchmarks or docs.
2. A fresh venv gets the wheel (``pip install --no-deps``) and borrows only the *dependencies* from
   the interpreter running this script, through a ``.pth`` line naming its site-packages. A line in a
   ``.pth`` file only extends ``sys.path``; the ``.pth`` files inside that directory (among them the
   editable install's, which points at the repository's ``src``) are not processed, so ``lrmpc`` can
   only come from the wheel. This keeps the check to seconds instead of re-installing torch.
3. From an empty directory, with ``PYTHONPATH`` cleared, the venv's ``lrmpc demo --mcap`` (LR-MPC with
   the shipped PENN, a built-in scenario) must succeed and write its files, and ``import lrmpc`` must
   resolve inside the venv.

Exit status 0 when everything holds; otherwise the failing step is printed and the status is 1.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tempfile
import venv
import zipfile
from pathlib import Path

REQUIRED = ("lrmpc/models/penn.pt", "lrmpc/models/attn_rnn.pt", "lrmpc/models/attn_rnn.json", "lrmpc/cli/main.py")
FORBIDDEN_PREFIXES = ("tests/", "benchmarks/", "docs/")
DEMO_FILES = ("episode.gif", "episode.mcap", "metrics.json", "trajectory.png")


def fail(message: str) -> None:
    print(f"check_wheel: FAILED: {message}", file=sys.stderr)
    sys.exit(1)


def check_contents(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [n for n in REQUIRED if n not in names]
    if missing:
        fail(f"{wheel.name} lacks {', '.join(missing)}")
    stray = sorted(n for n in names if n.startswith(FORBIDDEN_PREFIXES))
    if stray:
        fail(f"{wheel.name} ships files that are not part of the package: {stray[:5]}")
    print(f"check_wheel: {wheel.name}: {len(names)} files, models included")


def run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        fail(f"{' '.join(map(str, cmd))} exited {result.returncode}:\n{result.stdout}\n{result.stderr}")
    return result


def main() -> None:
    if len(sys.argv) != 2:
        fail("usage: check_wheel.py WHEEL")
    wheel = Path(sys.argv[1]).resolve()
    if not wheel.is_file():
        fail(f"no wheel at {wheel}")
    check_contents(wheel)
    with tempfile.TemporaryDirectory(prefix="lrmpc-wheel-") as tmp:
        root = Path(tmp)
        env_dir = root / "venv"
        venv.EnvBuilder(with_pip=True, symlinks=True).create(env_dir)
        python = env_dir / "bin" / "python"
        site = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip())
        (site / "_lrmpc_check_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["MPLBACKEND"] = "Agg"
        run([python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], env=env)
        work = root / "work"
        work.mkdir()
        where = run([python, "-c", "import lrmpc; print(lrmpc.__file__)"], cwd=work, env=env).stdout.strip()
        if not Path(where).is_relative_to(env_dir):
            fail(f"import lrmpc resolved to {where}, not to the wheel installed in {env_dir}")
        out = work / "demo"
        demo = run(
            [env_dir / "bin" / "lrmpc", "demo", "--mcap", "--max-frames", "20", "--out", str(out)], cwd=work, env=env
        )
        missing = [name for name in DEMO_FILES if not (out / name).is_file()]
        if missing:
            fail(f"lrmpc demo did not write {', '.join(missing)}")
        print(f"check_wheel: lrmpc from {where}")
        print("check_wheel: " + demo.stdout.strip().splitlines()[0])
    print("check_wheel: OK")


if __name__ == "__main__":
    main()
