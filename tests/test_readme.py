"""The README's "Use" section runs as written: its shell command makes the dataset, then its
first Python block trains, evaluates, saves, loads and acts, in a fresh interpreter with its own
Minari root; its second block (the maze's options) builds its agent on the main job's dataset.
Only the sizes shrink (fewer transitions, steps and episodes); each shrinking is checked to have
matched, so a README edit that moves them fails here instead of running long."""

import os
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
SHRINK = {"total_timesteps=2_000": "total_timesteps=50", "n_eval_episodes=20": "n_eval_episodes=2"}


def use_section() -> str:
    text = README.read_text()
    match = re.search(r"^## Use\n(.*?)^## ", text, flags=re.S | re.M)
    assert match, "README.md has no '## Use' section"
    return match.group(1)


def test_the_readme_use_example_runs_as_written(tmp_path):
    section = use_section()
    commands = re.findall(r"^    \.venv/bin/python -m (hdt_agent\.zoo .+)$", section, flags=re.M)
    assert len(commands) == 1, f"expected one shell command before the example, got {commands}"
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 2, "expected the example and the maze's options in the Use section"
    code, maze_options = blocks
    for old, new in SHRINK.items():
        assert old in code, f"the example no longer says {old!r}: update SHRINK"
        code = code.replace(old, new)
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari"),
           "HDT_AGENT_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}

    def run(*argv: str) -> str:
        done = subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        return done.stdout

    run("-m", *commands[0].split(), "--steps", "3000")
    out = run("-c", code + "\nprint('ran to the end', action.shape, subgoal.shape)\n")
    assert re.search(r"return \d+\.\d\d ± \d+\.\d\d", out), out
    assert "ran to the end (2,) (8,)" in out, out
    assert (tmp_path / "hdt_umaze.zip").exists()
    # The main job's dataset (README's first command), smaller.
    assert '"hdt/pointmaze/medium-v0"' in maze_options
    run("-m", "hdt_agent.zoo", "datasets", "make", "pointmaze-medium", "--steps", "3000")
    out = run("-c", "from hdt_agent import HDTAgent\n" + maze_options
              + "\nprint(agent.config.context_length, agent.config.rest_dims)\n")
    assert out.splitlines()[-1] == "5 [2, 3]", out
