"""MiniGrid (issue 47): the flat symbolic state, the BFS planner, the zoo's datasets, and HDT
on them through Minari, ``evaluate_policy``, the sub-goal wrapper and PPO."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("minigrid")

from gymnasium import spaces  # noqa: E402
from hdt_agent.wrappers import SubGoalObservationWrapper  # noqa: E402
from hdt_agent.zoo.datasets import make_dataset  # noqa: E402
from hdt_agent.zoo.experts.minigrid import FORWARD, PICKUP, TOGGLE, GridExpert  # noqa: E402
from hdt_agent.zoo.gridworld import (  # noqa: E402
    FLAT_MINIGRID,
    FlatStateMiniGrid,
    flat_minigrid_id,
    state_columns,
)
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402

from hdt_agent import HDTAgent  # noqa: E402

SMALL = dict(batch_size=32, context_length=4, embed_dim=32, n_layers=1, warmup_steps=10)


def play(env, act, seed):
    """One episode of ``act``: its observations, actions and return."""
    obs, _ = env.reset(seed=seed)
    observations, actions, total, done = [obs], [], 0.0, False
    while not done:
        action = act(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        actions.append(action)
        total += reward
        done = terminated or truncated
    return observations, actions, total


def test_the_state_vector_follows_the_key_and_the_door_through_an_episode():
    env = gym.make(flat_minigrid_id("DoorKey-8x8"))
    observations, actions, total = play(env, GridExpert(env), seed=3)
    grid = env.unwrapped
    columns = state_columns(1, 1)
    assert env.observation_space.shape == (len(columns),) == (16,)
    first = dict(zip(columns, observations[0], strict=True))
    env.reset(seed=3)  # the layout as the episode began
    # Against the grid itself: the key, the door and the goal where MiniGrid put them.
    for kind, (x, y) in (("key", (first["key0_x"], first["key0_y"])),
                         ("door", (first["door0_x"], first["door0_y"])),
                         ("goal", (first["goal_x"], first["goal_y"]))):
        assert grid.grid.get(int(x), int(y)).type == kind
    assert (first["x"], first["y"]) == tuple(grid.agent_pos)
    assert first[["east", "south", "west", "north"][grid.agent_dir]] == 1
    assert first["door0_locked"] == 1 and first["door0_open"] == 0 and first["key0_on_floor"] == 1
    # The planner picks the key up, then unlocks the door, then walks onto the goal.
    pickup, toggle = actions.index(PICKUP), actions.index(TOGGLE)
    assert pickup < toggle and actions[-1] == FORWARD and total > 0.9
    held = dict(zip(columns, observations[pickup + 1], strict=True))
    assert held["carrying"] == 1 and held["key0_on_floor"] == 0
    assert (held["key0_x"], held["key0_y"]) == (held["x"], held["y"])
    opened = dict(zip(columns, observations[toggle + 1], strict=True))
    assert opened["door0_open"] == 1 and opened["door0_locked"] == 0


def test_fourrooms_state_holds_its_four_doorways_which_move_every_episode():
    env = gym.make(flat_minigrid_id("FourRooms"))
    columns = state_columns(0, 0, 4)
    layouts = set()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        state = dict(zip(columns, obs, strict=True))
        grid = env.unwrapped.grid
        doorways = [(int(state[f"opening{k}_x"]), int(state[f"opening{k}_y"])) for k in range(4)]
        for x, y in doorways:  # a gap in a wall: no wall there, walls on two opposite sides
            assert grid.get(x, y) is None or grid.get(x, y).type == "goal"
            sides = [grid.get(x - 1, y), grid.get(x + 1, y), grid.get(x, y - 1),
                     grid.get(x, y + 1)]
            walls = [c is not None and c.type == "wall" for c in sides]
            assert (walls[0] and walls[1]) or (walls[2] and walls[3])
        layouts.add(tuple(doorways))
    assert len(layouts) > 1  # the doorways are drawn anew: the state must say where


def test_the_planner_takes_the_shortest_path_on_an_empty_room():
    # Empty-5x5: the agent starts at (1, 1) facing east, the goal is at (3, 3): two steps
    # east, a right turn, two steps south.
    env = FlatStateMiniGrid("MiniGrid-Empty-5x5-v0", n_keys=0, n_doors=0)
    _, actions, total = play(env, GridExpert(env), seed=0)
    assert actions == [FORWARD, FORWARD, 1, FORWARD, FORWARD]
    assert total == pytest.approx(1 - 0.9 * 5 / env.unwrapped.max_steps)


@pytest.mark.parametrize("stem", sorted(FLAT_MINIGRID))
def test_the_planner_solves_every_layout_and_random_actions_do_not(stem):
    env = gym.make(flat_minigrid_id(stem))
    planner = [play(env, GridExpert(env), seed=k)[2] for k in range(20)]
    noisy = [play(env, GridExpert(env, epsilon=0.2, seed=k), seed=k)[2] for k in range(20)]
    rng = np.random.default_rng(0)
    random = [play(env, lambda _: int(rng.integers(7)), seed=k)[2] for k in range(20)]
    assert min(planner) > 0 and min(noisy) > 0
    assert np.mean(random) < 0.2 * np.mean(planner)


def test_hdt_trains_on_a_zoo_minigrid_dataset_and_feeds_ppo_through_the_wrapper():
    make_dataset("minigrid-fourrooms", steps=400, force=True)
    agent = HDTAgent.from_minari("hdt/minigrid/fourrooms-v0", seed=0, **SMALL)
    assert agent.action_space == spaces.Discrete(7)
    assert agent.dataset.source.storage.metadata["ref_max_score"] > 0.5
    agent.learn(20)
    action, _ = agent.predict(agent.get_env().reset()[0])
    assert action.dtype == np.int64 and 0 <= int(action) < 7
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=2)
    assert 0 <= mean <= 1
    wrapped = SubGoalObservationWrapper(gym.make(flat_minigrid_id("FourRooms")), agent)
    ppo = PPO("MultiInputPolicy", wrapped, n_steps=32, batch_size=16, n_epochs=1, seed=0)
    ppo.set_logger(Logger(None, []))  # SB3's default logger leaves a folder in the temp root
    ppo.learn(32)
