"""Algorithm 1 as a library: collect a trajectory, hand its samples out, learn, evaluate, snapshot.

``LearningSession`` runs any algorithm of ``learners.ALGORITHMS`` against any ``Plant`` (a simulator now,
a remote rig later). It keeps the sample database D as contiguous arrays, does no I/O, and reports what
happens through typed events (``learners.events``) that the storage and service layers subscribe to. All randomness flows from one
numpy Generator, so a session is deterministic for a seed and resumable from
(samples, θ, Generator state, counters).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import asdict
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

import plants
from learners._guard import Guarded, guarded_call
from learners.config import ALGORITHMS, Common, ERConfig, resolve
from learners.evaluation import Evaluation, evaluate
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from learners.exploration import Explorer
from learners.hp import Session
from learners.memory import SampleMemory, Trajectory
from learners.plant import GymPlant, Plant
from learners.pruning import prune
from learners.qfunction import q_function
from learners.registry import BuildContext, Learner

FloatArray = NDArray[np.float64]


Observer = Callable[[int, int, FloatArray, FloatArray, float, dict[str, Any]], None]
"""Called after every plant step with (l, τ, x_{k+1}, u_k, r_{k+1}, info), l the trajectory running: for
live views."""


class _Emitter(list[Event]):
    """A list of events that tells a subscriber about each one as it is appended."""

    def __init__(self, on_event: Callable[[Event], None] | None) -> None:
        super().__init__()
        self._on_event = on_event

    def append(self, event: Event) -> None:
        super().append(event)
        if self._on_event is not None:
            self._on_event(event)


class LearningSession:
    def __init__(
        self,
        plant: Plant,
        algorithm: str,
        cfg: Session | None = None,
        *,
        seed: int = 0,
        eval_plant: Plant | None = None,
        eval_states: FloatArray | None = None,
        observer: Observer | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        """``eval_states`` replaces the plant's X0 (a real rig evaluates from its own set); ``observer`` sees
        every plant step; ``progress`` hears the fraction done during long learning stages."""
        self.plant = plant
        self.spec = plant.spec
        self.algorithm = algorithm
        self.cfg = cfg if cfg is not None else resolve(algorithm, self.spec.name)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.actions = self.spec.validate_actions(self.spec.actions)
        self.approx = q_function(self.spec, algorithm, asdict(self.cfg))
        self.memory = SampleMemory(self.spec.state_dim, self.spec.action_dim)
        self.algo = ALGORITHMS[algorithm]
        context = BuildContext(algorithm, self.cfg, self.spec, self.approx, self.memory, seed, progress)
        if self.algo.origin.kind == "built-in":
            self.learner: Learner = self.algo.build(context)
        else:  # a plug-in's learner: what it raises fails this session, named, never the pool
            who = f"learner {algorithm} ({self.algo.origin.name})"
            self.learner = Guarded(guarded_call(self.algo.build, f"{who}: build", context), who)
        if isinstance(plant, GymPlant) and plants.entry(self.spec.name).origin.kind != "built-in":
            self.plant = cast(Plant, Guarded(plant, f"plant {self.spec.name}"))
        self.explorer: Explorer | None = None
        if not self.algo.acts:
            # the lab explores (ε-greedy, softmax); a learner that acts explores by its own rules (DQN's
            # ε schedule, SAC's stochastic actor)
            assert isinstance(self.cfg, Common), (
                f"{algorithm}: a learner the lab explores for needs Common's fields"
            )
            self.explorer = Explorer(self.cfg)
        self.eval_plant = eval_plant if eval_plant is not None else self.plant
        self.eval_states = self.spec.x0_eval if eval_states is None else eval_states
        self.guide = self.spec.easy_mission_guide
        self.l = 0
        self.k = 0
        self.updates = 0
        self.curve: list[dict[str, float]] = []
        self.wall_learning = 0.0
        self.compute = {"wall": 0.0, "cpu": 0.0}
        """Seconds the trials and learning stages took so far (wall clock, this process's CPU)."""
        self.pruned = 0
        self.last_fault: str | None = None
        """The reason the latest trajectory was not learned from (a rig went safe), or None."""
        self.observer = observer

    @property
    def theta(self) -> FloatArray:
        return self.learner.theta

    @property
    def interaction_time(self) -> float:
        return self.k * self.spec.ts

    @property
    def done(self) -> bool:
        return self.l >= self.cfg.trajectories

    def _nearest_action(self, u: float) -> int:
        return int(np.argmin(np.abs(self.actions[:, 0] - u)))

    def _applied_index(self, applied: FloatArray) -> int | None:
        """The index of the action set's member equal to ``applied`` (to 1e-9), or None."""
        close = np.all(np.abs(self.actions - np.asarray(applied)) <= 1e-9, axis=1)
        hits = np.flatnonzero(close)
        return int(hits[0]) if hits.size else None

    def _choose(self, x: FloatArray, previous: int, guided: bool) -> tuple[int, FloatArray, bool]:
        """(index in the action set or −1 for a continuous action, the action, explored?) at x."""
        if guided and self.guide is not None:
            a = self._nearest_action(self.guide.action(x))
            return a, self.actions[a], True
        if self.algo.acts:
            u, a = self.learner.act(x)  # type: ignore[attr-defined]
            return a, u, False
        assert self.explorer is not None
        a, explored = self.explorer.choose(self.approx.q_values(self.theta, x), previous, self.rng)
        return a, self.actions[a], explored

    def exploration_state(self) -> dict[str, float]:
        """The exploration's strength now (ε, temperature; DQN's ε, SAC's entropy coefficient)."""
        if self.algo.acts:
            return dict(self.learner.exploration())  # type: ignore[attr-defined]
        assert self.explorer is not None
        return self.explorer.state()

    def collect(self) -> Trajectory:
        """Run one trajectory of at most T samples with the current policy plus exploration."""
        T = self.cfg.T
        sd, ad = self.spec.state_dim, self.spec.action_dim
        guided_steps = max(0, self.cfg.easy_mission_steps - self.cfg.easy_mission_shrink * self.l)
        X, Xn = np.zeros((T, sd)), np.zeros((T, sd))
        U, R = np.zeros((T, ad)), np.zeros(T)
        ui, uni = np.zeros(T, np.int64), np.zeros(T, np.int64)
        terminal = np.zeros(T, np.bool_)
        self.learner.begin_trajectory()
        # an online learner updates during the trial: keep θ to undo it if the plant faults the trial
        theta_before = self.learner.theta.copy() if self.learner.online else None
        x = self.plant.reset(self.rng)
        a, u, _ = self._choose(x, -1, guided_steps > 0)
        continuous = a < 0
        outcome = None
        fault: str | None = None
        verified = False
        differs = np.zeros(T, np.bool_)
        broken = np.zeros(T, np.bool_)
        n = 0
        for tau in range(T):
            x_next, r, term, info = self.plant.step(u)
            if self.observer is not None:
                self.observer(self.l + 1, tau, x_next, u, r, info)
            applied = info.get("applied")
            if applied is not None:
                # a real plant's word on what it applied (after its clipping, safe mode, watchdog) is what
                # the sample records; the index follows it when it is one of the action set (a continuous
                # action has none: any value the plant applied within its range is one)
                verified = True
                a_applied = -1 if continuous else self._applied_index(applied)
                differs[tau] = not np.array_equal(applied, u)
                if a_applied is None:
                    fault = fault or (
                        f"the plant applied {np.asarray(applied).tolist()}, not an action of the set"
                    )
                    a_applied = a
                U[tau] = applied
                a = a_applied
            else:
                U[tau] = u
            X[tau], R[tau], Xn[tau], ui[tau], terminal[tau] = x, r, x_next, a, term
            broken[tau] = bool(info.get("broken"))  # a rig's word that this was not one sampling period
            if tau > 0:
                uni[tau - 1] = a  # the action taken at x_k, as applied
            # The action at x′ is drawn now: SARSA's u′, and the next sample's u.
            a_next, u_next, explored_next = self._choose(x_next, a, tau + 1 < guided_steps)
            uni[tau] = a_next
            n = tau + 1
            fault = fault or info.get("fault")
            if fault is not None:
                break
            if self.learner.online:
                self.learner.observe(x, a, r, x_next, a_next, term, explored_next, applied=U[tau])
            x, a, u = x_next, a_next, u_next
            continuous = a < 0
            if term:
                outcome = info.get("outcome")
                break
        timing = self.plant.finish_trial()  # a rig goes safe while we learn
        if fault is not None and theta_before is not None:
            self.learner.theta = theta_before
        traj = Trajectory(
            l=self.l + 1,
            first_k=self.k,
            x=X[:n],
            u=U[:n],
            u_index=ui[:n],
            x_next=Xn[:n],
            r=R[:n],
            u_next_index=uni[:n],
            terminal=terminal[:n],
            outcome=outcome,
            guided_steps=min(guided_steps, n),
            timing=timing,
            fault=fault,
            applied_differs=differs[:n] if verified else None,
            broken=broken[:n] if broken[:n].any() else None,
        )
        return traj

    def _remember(self, traj: Trajectory) -> None:
        self.memory.add(traj)
        if isinstance(self.cfg, ERConfig):
            self.pruned += prune(self.memory, self.cfg.prune, self.cfg.prune_cap, self.spec)

    def warm_up(self) -> None:
        """Compile the kernels a trial uses now, not in the middle of a real-time trial."""
        x = (self.spec.state_low + self.spec.state_high) / 2
        self.approx.q_values(self.theta, x)
        self.approx.greedy(self.theta, x)

    def evaluate(self) -> Evaluation:
        return evaluate(
            self.eval_plant,
            self.approx,
            self.theta,
            self.eval_states,
            rng=np.random.default_rng(self.seed + 10**6),
        )

    def step(self, on_event: Callable[[Event], None] | None = None) -> list[Event]:
        """One pass of Algorithm 1's outer loop: a trajectory, its learning stage, maybe an evaluation.

        ``on_event`` sees each event the moment it happens (the trajectory before its learning stage);
        the list returned holds them all."""
        if self.done:
            raise RuntimeError("session already ran all its trajectories")
        events = _Emitter(on_event)
        if self.l == 0:
            events.append(self._evaluation_event())
        started = (time.perf_counter(), time.process_time())
        traj = self.collect()
        if traj.fault is None:
            self._remember(traj)
        self.l += 1
        self.k += traj.length
        events.append(
            TrajectoryCollected(
                self.l,
                traj,
                discounted_return=float(np.sum(traj.r * self.spec.gamma ** np.arange(traj.length))),
                interaction_time=self.interaction_time,
                samples=self.memory.size,
                exploration=self.exploration_state(),
                ended_at=time.time(),
            )
        )
        if traj.fault is not None:
            # not learned from: no learning stage, no evaluation; the caller pauses with the reason
            self.last_fault = traj.fault
            events.append(TrialFaulted(self.l, traj.fault))
            self._spent(started)
            return list(events)
        t0 = time.perf_counter()
        stats = self.learner.end_trajectory(self.memory, self.rng)
        self.wall_learning += time.perf_counter() - t0
        self.updates += int(stats.get("updates", 0))
        if self.explorer is not None:
            self.explorer.end_trajectory()
        self._spent(started)
        seconds = time.perf_counter() - t0
        events.append(
            StageDone(
                self.l,
                updates=int(stats.get("updates", 0)),
                total_updates=self.updates,
                seconds=seconds,
                mean_abs_td=stats.get("mean_abs_td"),
                samples=None if "samples" not in stats else int(stats["samples"]),
                metrics=self._metrics(stats, seconds),
            )
        )
        if self.l % self.cfg.eval_every == 0 or self.done:
            events.append(self._evaluation_event())
        return list(events)

    def _metrics(self, stats: Mapping[str, Any], seconds: float) -> dict[str, float]:
        """What the learner reported of this stage (every finite scalar, under its own name), with the
        exploration's strength after it, the replay set's size and the stage's wall time: the session's
        series beside its return."""
        out = {
            str(name): float(value)
            for name, value in stats.items()
            if isinstance(value, int | float | np.number)
            and not isinstance(value, bool)
            and np.isfinite(value)
        }
        exploration = self.exploration_state()
        if self.explorer is not None and isinstance(self.cfg, Common):
            # only the strategy in use: ε-greedy's ε or softmax's temperature
            exploration = {
                k: v
                for k, v in exploration.items()
                if k == ("epsilon" if self.cfg.exploration == "epsilon" else "temperature")
            }
        for name, value in exploration.items():
            if isinstance(value, int | float) and np.isfinite(value):
                out.setdefault(name, float(value))
        out.setdefault("replay_size", float(self.memory.size))
        out.setdefault("stage_seconds", seconds)
        return out

    def _spent(self, started: tuple[float, float]) -> None:
        self.compute["wall"] += time.perf_counter() - started[0]
        self.compute["cpu"] += time.process_time() - started[1]

    def _evaluation_event(self) -> Evaluated:
        ev = self.evaluate()
        event = Evaluated(
            self.l,
            interaction_time=self.interaction_time,
            mean_return=ev.mean_return,
            returns=ev.returns.tolist(),
            horizon=ev.horizon,
            outcomes=ev.outcomes,
            timing=ev.timing,
            compute=dict(self.compute),
            updates=self.updates,
        )
        self.curve.append(event.point)
        return event

    def run(self, on_event: Callable[[Event], None] | None = None) -> list[dict[str, float]]:
        while not self.done:
            self.step(on_event)
        return self.curve

    # --- resume ------------------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Everything beyond the samples that a bit-exact resume needs."""
        return {
            "l": self.l,
            "k": self.k,
            "updates": self.updates,
            "theta": self.theta.copy(),
            "trace": getattr(self.learner, "trace", None),
            "rng": self.rng.bit_generator.state,
            "exploration": self.exploration_state(),
            "curve": [dict(p) for p in self.curve],
            "compute": dict(self.compute),
            "config": asdict(self.cfg),
        }

    def restore(self, snapshot: dict[str, Any], trajectories: list[Trajectory]) -> None:
        """Load a snapshot and the trajectories collected up to it (in order); faulted ones stay out of D,
        as they did when they were collected."""
        for traj in trajectories:
            if traj.fault is None:
                self._remember(traj)
        self.l, self.k, self.updates = int(snapshot["l"]), int(snapshot["k"]), int(snapshot["updates"])
        self.learner.theta = np.array(snapshot["theta"], dtype=np.float64)
        self.rng.bit_generator.state = snapshot["rng"]
        if self.explorer is not None:
            self.explorer.restore(snapshot["exploration"])
        # snapshots stored before compute was counted start it from zero
        self.compute = {k: float(v) for k, v in snapshot.get("compute", {"wall": 0.0, "cpu": 0.0}).items()}
        # snapshots stored before the index was named l call it "trajectory"
        self.curve = [
            {
                "l": p["l"] if "l" in p else p["trajectory"],
                "interaction_time": p["interaction_time"],
                "return": p["return"],
            }
            for p in snapshot["curve"]
        ]
