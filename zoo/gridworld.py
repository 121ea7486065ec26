"""MiniGrid as flat state vectors: the envs the zoo's MiniGrid datasets are recorded in and
evaluated on.

MiniGrid's own observation is a 7x7 egocentric view, a direction and a mission string, which
is neither Markov (the goal may be out of view) nor a state the high level could propose as a
sub-goal. :class:`FlatStateMiniGrid` observes the task's whole symbolic state instead, one
float32 vector::

    [x, y, facing east, south, west, north, carrying a key,
     goal x, goal y,
     per key:  x, y, on the floor   (a carried key is where the agent is, not on the floor)
     per door: x, y, open, locked
     per opening: x, y]             (a gap in a wall, walls on either side: FourRooms' doorways,
                                    the goal's cell too when it lies in one)

FourRooms draws its doorways anew every episode, so without the openings the state would not
say where the way through lies. (Measured at the zoo's 3k steps: HDT, DT and BC reached about
0.28 of the planner's 0.85 without them, and HDT reached the same with them, so the doorways
are not what limits a short run: zoo/results/discrete/README.md.)

Keys and doors are listed in the grid's order at reset (row by row, as MiniGrid stores it), and
their number is fixed per env id, so every episode's vector has the same
slots. Rewards, terminations and MiniGrid's own step limit are the env's. Registered ids (the
entry point is this module, so a dataset's stored EnvSpec rebuilds the env; needs ``minigrid``,
``EXTRAS=minigrid``)::

    hdt/MiniGridState-FourRooms-v0      (no keys, no doors: the rooms open onto each other)
    hdt/MiniGridState-DoorKey-8x8-v0    (one key, one locked door)
    hdt/MiniGridState-MultiRoom-N4-S5-v0  (three closed doors in a chain of four rooms)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["FLAT_MINIGRID", "FlatStateMiniGrid", "flat_minigrid_id", "state_columns"]

# flat id stem -> (MiniGrid id, keys, doors, openings)
FLAT_MINIGRID: dict[str, tuple[str, int, int, int]] = {
    "FourRooms": ("MiniGrid-FourRooms-v0", 0, 0, 4),
    "DoorKey-8x8": ("MiniGrid-DoorKey-8x8-v0", 1, 1, 0),
    "MultiRoom-N4-S5": ("MiniGrid-MultiRoom-N4-S5-v1", 0, 3, 0),
}


def flat_minigrid_id(stem: str) -> str:
    """The registered id of a flat-state MiniGrid env, e.g. ``hdt/MiniGridState-FourRooms-v0``.

    :param stem: a key of :data:`FLAT_MINIGRID`.
    """
    if stem not in FLAT_MINIGRID:
        raise ValueError(f"unknown MiniGrid layout {stem!r}; choose one of {sorted(FLAT_MINIGRID)}")
    return f"hdt/MiniGridState-{stem}-v0"


def state_columns(n_keys: int, n_doors: int, n_openings: int = 0) -> list[str]:
    """The name of each slot of the state vector (see the module's docstring)."""
    columns = ["x", "y", "east", "south", "west", "north", "carrying", "goal_x", "goal_y"]
    columns += [f"key{k}_{part}" for k in range(n_keys) for part in ("x", "y", "on_floor")]
    columns += [f"door{k}_{part}" for k in range(n_doors)
                for part in ("x", "y", "open", "locked")]
    columns += [f"opening{k}_{part}" for k in range(n_openings) for part in ("x", "y")]
    return columns


class FlatStateMiniGrid(gym.ObservationWrapper):
    """A MiniGrid env observed as its symbolic state vector (the module's docstring).

    :param minigrid_id: the MiniGrid env, e.g. ``"MiniGrid-DoorKey-8x8-v0"``.
    :param n_keys: the keys every layout of the env holds.
    :param n_doors: the doors every layout of the env holds.
    :param n_openings: the wall gaps every layout holds (empty cells with a wall on both
        sides, left and right or above and below).
    :param kwargs: passed to ``gym.make(minigrid_id)``.
    """

    def __init__(self, minigrid_id: str, n_keys: int, n_doors: int, n_openings: int = 0,
                 **kwargs: Any) -> None:
        try:
            import minigrid  # noqa: F401  (registers the MiniGrid ids)
        except ModuleNotFoundError:
            raise ModuleNotFoundError(
                "the zoo's MiniGrid envs need the minigrid package: install it with "
                "`EXTRAS=minigrid bash scripts/install.sh` (or pip install minigrid)") from None

        super().__init__(gym.make(minigrid_id, **kwargs))
        self.n_keys, self.n_doors, self.n_openings = n_keys, n_doors, n_openings
        size = float(max(self.unwrapped.width, self.unwrapped.height))
        width = len(state_columns(n_keys, n_doors, n_openings))
        self.observation_space = spaces.Box(0.0, size, (width,), np.float32)
        # Per object found at reset, where it lies (layouts do not always set cur_pos).
        self.keys: list[tuple[Any, tuple[int, int]]] = []
        self.doors: list[tuple[Any, tuple[int, int]]] = []
        self.goal = (0, 0)
        self.openings: list[tuple[int, int]] = []

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        _, info = self.env.reset(**kwargs)
        width = self.unwrapped.width
        found: dict[str, list[tuple[Any, tuple[int, int]]]] = {"key": [], "door": [], "goal": []}
        for index, cell in enumerate(self.unwrapped.grid.grid):
            if cell is not None and cell.type in found:
                found[cell.type].append((cell, (index % width, index // width)))
        self.keys, self.doors = found["key"], found["door"]
        if (len(self.keys), len(self.doors), len(found["goal"])) != (self.n_keys, self.n_doors,
                                                                      1):
            raise RuntimeError(
                f"the layout holds {len(self.keys)} keys, {len(self.doors)} doors and "
                f"{len(found['goal'])} goals; this wrapper has slots for {self.n_keys}, "
                f"{self.n_doors} and 1")
        self.goal = found["goal"][0][1]
        if self.n_openings:
            self.openings = self._openings()
            if len(self.openings) != self.n_openings:
                raise RuntimeError(f"the layout holds {len(self.openings)} openings; this "
                                   f"wrapper has slots for {self.n_openings}")
        return self.observation(None), info

    def _openings(self) -> list[tuple[int, int]]:
        """Cells that are no wall (empty, or holding the goal) with a wall on both sides (left
        and right, or above and below), in the grid's order."""
        grid = self.unwrapped.grid

        def wall(x: int, y: int) -> bool:
            cell = grid.get(x, y)
            return cell is not None and cell.type == "wall"

        return [(x, y) for y in range(1, grid.height - 1) for x in range(1, grid.width - 1)
                if not wall(x, y) and ((wall(x - 1, y) and wall(x + 1, y))
                                       or (wall(x, y - 1) and wall(x, y + 1)))]

    def observation(self, observation: Any) -> np.ndarray:
        env = self.unwrapped
        x, y = env.agent_pos
        carrying = env.carrying
        state = [x, y, *np.eye(4)[env.agent_dir], carrying is not None and carrying.type == "key",
                 *self.goal]
        for k, (key, placed) in enumerate(self.keys):
            if key is carrying:
                state += [x, y, False]
                continue
            if key.cur_pos is not None and tuple(key.cur_pos) != (-1, -1):
                placed = tuple(key.cur_pos)  # dropped somewhere else
                self.keys[k] = (key, placed)
            state += [*placed, True]
        for door, where in self.doors:
            state += [*where, door.is_open, door.is_locked]
        for where in self.openings:
            state += [*where]
        return np.asarray(state, dtype=np.float32)


def _register() -> None:
    for stem, (minigrid_id, n_keys, n_doors, n_openings) in FLAT_MINIGRID.items():
        env_id = flat_minigrid_id(stem)
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="hdt_agent.zoo.gridworld:FlatStateMiniGrid",
                         kwargs={"minigrid_id": minigrid_id, "n_keys": n_keys,
                                 "n_doors": n_doors, "n_openings": n_openings},
                         disable_env_checker=True)


_register()
