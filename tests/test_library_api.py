"""The library API (issue 25): a saved genome as a controller, the Gymnasium environments,
and the README's "Use it from Python" snippets, run as written on a real run folder."""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ens3_mj
import ens3_mj.gym
from ens3_mj.config import TaskSpec
from ens3_mj.errors import UserError
from ens3_mj.evaluation import Rollout
from ens3_mj.rundir import RunDir

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).resolve().parent / "golden" / "obstacle"


def _snippets() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Use it from Python", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_controller_scores_what_the_evaluator_scored():
    """The controller in the dm_control task gives the fast evaluator's fitness, bit for bit,
    for the run's validated winner (its own world from config.yaml)."""
    policy = ens3_mj.controller(GOLDEN)
    spec = TaskSpec.from_config(RunDir(GOLDEN).load_config())
    assert policy.genome.to_dict() == RunDir(GOLDEN).best().to_dict()
    for seed in (1, 7):
        env = ens3_mj.load(policy.spec, seed=seed)
        ts, total = env.reset(), 0.0
        while not ts.last():
            ts = env.step(policy(ts))
            total += ts.reward
        assert total == Rollout(spec).run(policy.genome, seed).fitness
    a = policy.act({"proximity": np.zeros(8), "light": np.full(8, 500.0)})
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)


def test_controller_refuses_what_it_cannot_drive(tmp_path):
    with pytest.raises(UserError, match="not found"):
        ens3_mj.controller(tmp_path / "nope.json")
    lone = tmp_path / "g.json"
    shutil.copy(GOLDEN / "best.json", lone)
    with pytest.raises(UserError, match="task=NAME"):
        ens3_mj.controller(lone)  # no config.yaml beside it
    with pytest.raises(UserError, match="inputs do not match"):
        ens3_mj.controller(lone, task="light")  # obstacle genome: 8 inputs, light has 16


def test_gymnasium_envs_pass_the_checker_and_keep_the_task():
    assert {f"ens3_mj/Khepera-{t}-v0" for t in ens3_mj.known_tasks()} <= set(
        gymnasium.registry)
    env = gymnasium.make("ens3_mj/Khepera-obstacle-v0", overrides=["steps=60"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures
        check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (2,) and env.action_space.low.shape == (2,)
    # a random policy: an episode ends by the step limit (truncated) or a collision
    env.action_space.seed(0)
    obs, _ = env.reset(seed=3)
    steps, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(reward)
        steps, done = steps + 1, terminated or truncated
    assert (terminated and info["collided"]) or (truncated and steps == 60)
    with pytest.raises(ValueError, match="2 finite motor signals"):
        env.unwrapped.step([0.5])
    env.close()
    env.close()  # twice is allowed


def test_gymnasium_episode_of_an_evolved_genome_scores_its_fitness():
    policy = ens3_mj.controller(GOLDEN / "best.json", task="obstacle")
    env = gymnasium.make("ens3_mj/Khepera-obstacle-v0", overrides=["steps=150"])
    obs, _ = env.reset(seed=5)
    policy.reset()
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        total += reward
        done = terminated or truncated
    env.close()
    spec = ens3_mj.load("obstacle", overrides=["steps=150"]).task.spec
    assert total == Rollout(spec).run(policy.genome, 5).fitness


def test_readme_snippets_run_as_written(tmp_path, monkeypatch, capsys):
    snippets = _snippets()
    assert len(snippets) == 4
    run = tmp_path / "runs" / "obstacle-seed0"
    shutil.copytree(GOLDEN, run)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for code in snippets:
        file = re.match(r"# (\w+\.py)", code)
        if file:  # a module the next snippets use: written where the reader would put it
            (tmp_path / file.group(1)).write_text(code)
            continue
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert re.search(r"clear_drive = \d+\.\d", out)
    f1 = float(re.search(r"F1 = ([-\d.]+)", out).group(1))
    spec = TaskSpec.from_config(RunDir(run).load_config())
    assert f1 == pytest.approx(Rollout(spec).run(RunDir(run).best(), 1).fitness, abs=0.05)


def test_a_command_without_the_venv_is_one_line():
    """`python -m ens3_mj.evolve` from an interpreter without the dependencies (here: the
    venv's own, with its site-packages switched off by -S) names the interpreter to use."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-S", "-m", "ens3_mj.evolve", "task=light"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "cannot import" in lines[0] and ".venv/bin/python" in lines[0], lines
