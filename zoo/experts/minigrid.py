"""MiniGrid's scripted expert: breadth-first search over (cell, facing) that fetches the key a
locked door needs, opens the doors on its way and walks onto the goal.

Each step it plans afresh from the env's own state (so it recovers from any random action):
the shortest sequence of turns and moves to the goal, through open doors, closed ones (it
toggles a closed door before stepping into it) and locked ones only while it carries a key.
When no such path exists (a locked door in the way, no key in hand) it plans to face the key
instead and picks it up. With ``epsilon`` > 0 it takes a uniformly random action that often, so
its data is not an oracle's.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["GridExpert", "LEFT", "RIGHT", "FORWARD", "PICKUP", "TOGGLE"]

LEFT, RIGHT, FORWARD, PICKUP, TOGGLE = 0, 1, 2, 3, 5  # MiniGrid's action indices
STEP = ((1, 0), (0, 1), (-1, 0), (0, -1))  # MiniGrid's directions: east, south, west, north


class GridExpert:
    """The planner above as ``expert(observation) -> action`` (the observation is unused: the
    plan reads the env).

    :param env: a MiniGrid env (any wrapper depth), e.g. a
        :class:`~hdt_agent.zoo.gridworld.FlatStateMiniGrid`.
    :param epsilon: the share of uniformly random actions.
    :param seed: seeds the random actions.
    """

    def __init__(self, env: gym.Env, epsilon: float = 0.0, seed: int | None = None) -> None:
        if not 0 <= epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        self.env = env.unwrapped
        self.epsilon = epsilon
        self.rng = np.random.default_rng(seed)
        self.n_actions = int(env.action_space.n)

    def __call__(self, observation: Any = None) -> int:
        if self.epsilon and self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        return self.plan()

    def plan(self) -> int:
        """The planner's action in the env's current state."""
        env = self.env
        carrying_key = env.carrying is not None and env.carrying.type == "key"
        start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
        path = self._search(start, lambda x, y: self._cell(x, y, "goal"), carrying_key)
        if path is None and not carrying_key:
            # Face a key, then pick it up.
            path = self._search(start, None, carrying_key, face="key")
            if path == []:
                return PICKUP
        if not path:
            return FORWARD  # nowhere to go (cannot happen on the zoo's layouts): bump
        action = path[0]
        if action == FORWARD:
            ahead = env.grid.get(*env.front_pos)
            if ahead is not None and ahead.type == "door" and not ahead.is_open:
                return TOGGLE
        return action

    def _cell(self, x: int, y: int, kind: str) -> bool:
        cell = self.env.grid.get(x, y)
        return cell is not None and cell.type == kind

    def _passable(self, x: int, y: int, carrying_key: bool) -> bool:
        cell = self.env.grid.get(x, y)
        if cell is None or cell.type == "goal":
            return True
        if cell.type == "door":
            return cell.is_open or not cell.is_locked or carrying_key
        return False

    def _search(self, start: tuple[int, int, int], reached: Any, carrying_key: bool,
                face: str | None = None) -> list[int] | None:
        """The shortest actions from ``start`` (x, y, direction) to a cell where ``reached(x,
        y)`` holds or, with ``face``, to facing a cell of that kind; ``None`` if unreachable."""
        def done(x: int, y: int, d: int) -> bool:
            if face is None:
                return bool(reached(x, y))
            dx, dy = STEP[d]
            return self._cell(x + dx, y + dy, face)

        parents: dict[tuple[int, int, int], tuple[tuple[int, int, int], int] | None] = {
            start: None}
        queue = deque([start])
        width, height = self.env.width, self.env.height
        while queue:
            node = queue.popleft()
            if done(*node):
                actions = []
                while parents[node] is not None:
                    node, action = parents[node]  # type: ignore[misc]
                    actions.append(action)
                return actions[::-1]
            x, y, d = node
            dx, dy = STEP[d]
            moves = [((x, y, (d - 1) % 4), LEFT), ((x, y, (d + 1) % 4), RIGHT)]
            if 0 <= x + dx < width and 0 <= y + dy < height and self._passable(
                    x + dx, y + dy, carrying_key):
                moves.append(((x + dx, y + dy, d), FORWARD))
            for child, action in moves:
                if child not in parents:
                    parents[child] = (node, action)
                    queue.append(child)
        return None
