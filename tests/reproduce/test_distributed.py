"""The pipeline's stages as Ray tasks (``visnav reproduce --ray``): the same caching rule and records as
in-process, failed stages reported with those they block, and a local Ray instance that leaves no process,
token or temporary folder behind, also when the command is interrupted with Ctrl-C."""

from __future__ import annotations

import importlib.util
import operator
import os
import signal
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import pytest

from tests.ray_helpers import listening, ray_daemons, wait_gone
from visnav.reproduce.pipeline import INPUTS_FILE, Stage, StagesFailed, run_stages

psutil = pytest.importorskip("psutil")
if importlib.util.find_spec("ray") is None:  # not imported here: the command imports it as a user's run does
    pytest.skip("needs ray", allow_module_level=True)


def writes(path: Path):
    # stdlib callables only: Ray's workers must be able to unpickle the stage without this test module
    return partial(Path.write_text, path, path.name)


def test_stages_in_a_ray_pool_follow_the_caching_rule_and_report_failures(tmp_path, short_tmp, monkeypatch):
    from visnav.reproduce.distributed import RayPool

    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # where Ray would write an auth token
    out = tmp_path / "out"
    out.mkdir()
    fails = out / "c"
    stages = [Stage("a", writes(out / "a"), (out / "a",)),
              Stage("b", writes(out / "b"), (out / "b",), needs=("a",)),
              Stage("c", partial(operator.truediv, 1, 0), (fails,)),
              Stage("d", writes(out / "d"), (out / "d",), needs=("c",)),
              Stage("e", writes(out / "e"), (out / "e",), exclusive=True)]
    lines: list[str] = []
    with RayPool(num_cpus=2) as pool:
        temp = Path(pool.session._temp)
        assert temp.parent == short_tmp and temp.is_dir()
        with pytest.raises(StagesFailed) as info:
            run_stages(out, stages, log=lines.append, pool=pool)
        assert set(info.value.failed) == {"c"} and info.value.blocked == ["d"]
        assert isinstance(info.value.failed["c"], ZeroDivisionError)
        assert not [c.laddr for c in listening(temp) if c.laddr.ip not in ("127.0.0.1", "::ffff:127.0.0.1", "::1")]
        assert listening(temp), "no Ray server found to check"
        assert [p.name for p in sorted(out.iterdir()) if p.name != INPUTS_FILE and p.suffix != ".json"] == \
            ["a", "b", "e"]
        assert any(line.endswith("b ...") for line in lines) and any("c: FAILED: ZeroDivisionError" in line
                                                                  for line in lines)
        # b started only once a had ended
        assert next(i for i, x in enumerate(lines) if x.startswith("[1/5] a: ")) < lines.index("[2/5] b ...")

        # the rerun skips what finished and redoes the failed stage (now fixed) and the one it blocked
        stages[2] = Stage("c", writes(fails), (fails,))
        lines.clear()
        seconds = run_stages(out, stages, log=lines.append, pool=pool)
        assert set(seconds) == {"c", "d"}
        assert "3 of 5 stages done before with the same inputs: skipped" in lines
    assert not temp.exists()
    assert not wait_gone(temp)
    assert not (tmp_path / "home" / ".ray").exists()
    assert not list(short_tmp.glob("visnav-ray-*"))


def test_without_ray_nothing_imports_it():
    code = ("import sys; import visnav.commands.reproduce, visnav.reproduce.run, visnav.reproduce.pipeline; "
            "from visnav.cli import build_parser; build_parser(); assert 'ray' not in sys.modules, 'ray imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_ctrl_c_leaves_no_ray_process_or_folder(tmp_path, short_tmp):
    temp, home = short_tmp, tmp_path / "home"
    env = {**os.environ, "TMPDIR": str(temp), "HOME": str(home), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "visnav.cli", "reproduce", "--preset", "smoke", "--out",
                             str(tmp_path / "out"), "--ray"], env=env, stderr=subprocess.PIPE, text=True)
    try:
        seen = []
        for line in proc.stderr:  # wait until trainings run as Ray tasks
            seen.append(line)
            if line.rstrip().endswith("train/improved_reinforce/seed1 ..."):
                break
        else:
            pytest.fail(f"no training started: {''.join(seen)[-2000:]}")
        time.sleep(3)
        assert any("raylet" in p for p in ray_daemons(temp)), "the run has no Ray daemons to stop"
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=90)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, rest[-2000:]
    assert not wait_gone(temp), "Ray processes left after Ctrl-C"
    assert not list(temp.glob("visnav-ray-*"))  # other libraries (torch) may keep their caches there
    assert not (home / ".ray").exists()
