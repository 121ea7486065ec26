"""The scripted FrankaKitchen expert completes kitchen-complete's tasks, by the env's own count."""

import numpy as np
from hdt_agent.zoo.datasets.kitchen import completion_steps, kitchen_episodes, make_env
from hdt_agent.zoo.experts.kitchen import KITCHEN_TASKS, KitchenExpert


def test_noiseless_expert_completes_all_four_tasks_in_seeded_episodes():
    env = make_env()
    expert = KitchenExpert(env)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        expert.reset()
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(expert(obs))
            done = terminated or truncated
        # Every task was completed during the episode, and all four still hold at its end
        # (with remove_task_when_completed=False the reward counts the tasks holding now).
        assert sorted(info["episode_task_completions"]) == sorted(KITCHEN_TASKS)
        assert reward == len(KITCHEN_TASKS)
    env.close()


def test_kitchen_episodes_yield_dict_observation_buffers():
    env = make_env(terminate_on_tasks_completed=True)
    episode = next(kitchen_episodes(env, noise=0.1, seed=3))
    steps = len(episode.rewards)
    assert episode.seed == 3 and episode.actions.shape == (steps, 9)
    assert np.abs(episode.actions).max() <= 1.0
    assert episode.observations["observation"].shape == (steps + 1, 59)
    assert episode.observations["achieved_goal"]["kettle"].shape == (steps + 1, 7)
    # Terminated as soon as the last task was done, which the observations show too.
    assert episode.terminations[-1] and sum(episode.rewards) > 0
    assert max(completion_steps(episode).values()) == steps
    env.close()


def test_the_zoo_kitchen_dataset_has_the_official_layout_and_references(minari_root,
                                                                        monkeypatch):
    from hdt_agent.zoo.datasets import kitchen, load_dataset, make_dataset

    monkeypatch.setattr(kitchen, "REFERENCE_EPISODES", 2)
    make_dataset("kitchen-complete", steps=300, seed=0)
    dataset = load_dataset("hdt/kitchen/complete-v0")
    # The env's space is D4RL/kitchen/complete-v2's (tests/test_zoo_datasets.py checks that).
    assert dataset.observation_space == make_env().observation_space
    episodes = list(dataset.iterate_episodes())
    assert dataset.total_steps >= 300 and len(episodes) == 2
    for episode in episodes:  # each demonstration ends once all four tasks hold: reward 4
        assert episode.terminations[-1] and episode.rewards[-1] == len(KITCHEN_TASKS)
    meta = dataset.storage.metadata
    assert meta["ref_max_score"] == len(KITCHEN_TASKS)  # the expert completes all four
    assert 0 <= meta["ref_min_score"] < 1
    # The eval env pays each task once: the expert's return there is the count of tasks.
    env = dataset.recover_environment(eval_env=True)
    expert = KitchenExpert(env)
    obs, _ = env.reset(seed=5)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(expert(obs))
        total, done = total + reward, terminated or truncated
    assert total == len(KITCHEN_TASKS) and terminated
