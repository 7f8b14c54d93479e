"""Sparse MountainCar and sparse CartpoleSwingup of thesis ch. 3, rebuilt in Box2D (pybox2d)
from rllab's scene descriptions (spec §3.1-3.2; Gymnasium has no equivalent: its
MountainCarContinuous is another system).

Both worlds: gravity (0, −10), 0.05 s per step with 8 velocity and 3 position iterations,
one world step per env step, no sleeping. Episodes last at most 500 steps. Box2D keeps
contact impulses for warm starting that cannot be exported, so these envs do not offer
`get_state` (a restore restarts their episodes, seeded).
"""

from __future__ import annotations

import math
from typing import Any

import Box2D
import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["SparseCartpoleSwingupEnv", "SparseMountainCarEnv"]

DT, VELOCITY_ITERS, POSITION_ITERS = 0.05, 8, 3
MAX_STEPS = 500


def _world() -> Any:
    world = Box2D.b2World(gravity=(0, -10), doSleep=False)
    world.warmStarting, world.continuousPhysics, world.subStepping = True, True, False
    return world


class _Box2DTask(gym.Env[np.ndarray, np.ndarray]):
    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium API

    def __init__(self, low: float, high: float, obs_dim: int) -> None:
        self.action_space = spaces.Box(low, high, (1,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
        self._steps = 0
        self.world: Any = None

    def _build(self) -> None:
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._build()  # a fresh world: nothing of the last episode (warm starts) survives
        self._steps = 0
        return self._observe(), {}

    def _observe(self) -> np.ndarray:
        raise NotImplementedError


class SparseMountainCarEnv(_Box2DTask):
    """A 0.4 kg cart on the track y = 1 − cos(πx/2), x ∈ [−2, 2]; a force of a ∈ [−1, 1] N
    along the cart's own axis. Obs [x, ẋ]; done at x ≥ 0.6 (the goal) or |x| ≥ 2, with
    reward 1 on that step (both ends pay, as rllab's sparse version did), else 0."""

    GOAL_X, MAX_X = 0.6, 2.0

    def __init__(self) -> None:
        super().__init__(-1.0, 1.0, 2)

    def _build(self) -> None:
        self.world = world = _world()
        track = world.CreateStaticBody(position=(0, 1))
        vertices = [(0.02 * i, math.sin((i / 100 - 0.5) * math.pi)) for i in range(-100, 101)]
        track.CreateFixture(shape=Box2D.b2ChainShape(vertices_chain=vertices), friction=0.2)
        self.cart = world.CreateDynamicBody(position=(0, 0.05), angle=0.0)
        self.cart.CreatePolygonFixture(box=(0.2, 0.1), density=5.0, friction=0.0005)
        self.cart.linearVelocity = (float(self.np_random.uniform(-1.0, 1.0)), 0.0)

    def _observe(self) -> np.ndarray:
        return np.array([self.cart.position[0], self.cart.linearVelocity[0]])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        force = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1, 1))
        cart = self.cart
        cart.ApplyForce(cart.GetWorldVector((force, 0.0)), cart.worldCenter, True)
        self.world.Step(DT, VELOCITY_ITERS, POSITION_ITERS)
        self._steps += 1
        x = float(cart.position[0])
        done = x >= self.GOAL_X or abs(x) >= self.MAX_X
        return (self._observe(), float(done), done, self._steps >= MAX_STEPS and not done,
                {"cost": 0.0, "goal_met": x >= self.GOAL_X})


class SparseCartpoleSwingupEnv(_Box2DTask):
    """A 1 kg cart on a rail with a 0.1 kg, 1 m pole hinged on top; a horizontal force
    a ∈ [−10, 10] N. Obs [x, ẋ, θ, θ̇] with θ = 0 upright, not wrapped. The pole starts
    hanging (θ ~ U(π−1, π+1)); reward 1 while cos θ > 0.8, else 0; done at |x| > 3."""

    MAX_X = 3.0
    CART_W, CART_H = 4 / math.sqrt(12), 3 / math.sqrt(12)

    def __init__(self) -> None:
        super().__init__(-10.0, 10.0, 4)

    def _build(self) -> None:
        self.world = world = _world()
        w, h = self.CART_W, self.CART_H
        track = world.CreateStaticBody(position=(0, h / 2))
        track.CreatePolygonFixture(box=(100, 0.1), friction=2e-6, groupIndex=-1)
        self.cart = world.CreateDynamicBody(position=(0, h / 2))
        self.cart.CreatePolygonFixture(box=(w / 2, h / 2), density=1.0, friction=0.0005)
        self.pole = world.CreateDynamicBody(position=(0, h))
        self.pole.CreatePolygonFixture(
            vertices=[(-0.05, 0.0), (0.05, 0.0), (0.05, 1.0), (-0.05, 1.0)], density=1.0,
            friction=2e-6, groupIndex=-1)
        world.CreateRevoluteJoint(bodyA=self.cart, bodyB=self.pole, anchor=(0, h))
        world.CreatePrismaticJoint(bodyA=track, bodyB=self.cart, localAnchorA=(0, 0),
                                   localAnchorB=(0, 0), axis=(1, 0))
        rng = self.np_random
        x, xdot = rng.uniform(-1.0, 1.0), rng.uniform(-2.0, 2.0)
        theta, thetadot = rng.uniform(math.pi - 1, math.pi + 1), rng.uniform(-3.0, 3.0)
        # Only the cart is moved; the joint pulls the pole along on the first step (rllab).
        self.cart.position = (float(x), h / 2)
        self.cart.linearVelocity = (float(xdot), 0.0)
        self.pole.angle = float(theta)
        self.pole.angularVelocity = float(thetadot)

    def _observe(self) -> np.ndarray:
        return np.array([self.cart.position[0], self.cart.linearVelocity[0], self.pole.angle,
                         self.pole.angularVelocity])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        force = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -10, 10))
        self.cart.ApplyForce((force, 0.0), self.cart.worldCenter, True)
        self.world.Step(DT, VELOCITY_ITERS, POSITION_ITERS)
        self._steps += 1
        done = abs(float(self.cart.position[0])) > self.MAX_X
        reward = 0.0 if done else float(math.cos(self.pole.angle) > 0.8)
        return self._observe(), reward, done, self._steps >= MAX_STEPS and not done, \
            {"cost": 0.0}
