"""benchmarks/main_job.py's warm rows time what they say: each kernel variant runs with exactly
its NATSYNTH_KERNEL (``unset`` with none at all, whatever the invoking shell has), and a setting
it cannot time is refused before anything runs (issue 28, the main job's record)."""

from __future__ import annotations

import pytest

from benchmarks import main_job


@pytest.mark.parametrize("shell", [{}, {"NATSYNTH_KERNEL": "auto"}, {"NATSYNTH_KERNEL": "numpy"}])
def test_each_variant_runs_with_its_own_kernel_setting(shell):
    env = {"PATH": "/bin", **shell}
    assert "NATSYNTH_KERNEL" not in main_job._kernel_env(env, "unset")
    assert main_job._kernel_env(env, "auto") == {"PATH": "/bin", "NATSYNTH_KERNEL": "auto"}
    assert env == {"PATH": "/bin", **shell}                    # the caller's dict is left alone


def test_a_kernel_setting_it_cannot_time_is_refused_first(capsys):
    with pytest.raises(SystemExit) as e:
        main_job.main(["--kernels", "unset,fast", "--no-warm"])
    assert e.value.code == 2 and "--kernels: fast" in capsys.readouterr().err
