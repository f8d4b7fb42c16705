"""The fallback that learns: an online OMPL plan becomes a demonstration and a new model version.

When neither the learned plan nor the scaled search nor the reversed plan passes verification,
:class:`OnlineLearner` plans the environment with OMPL (``[online] planner`` and ``budget_s``;
AORRTC finds a first path in milliseconds here), times it like a demonstration
(:func:`.demos.time_parameterize`, denser samples so that the sample-to-sample bound of
:mod:`.verify` is tight) and verifies it on the envelope like every other plan
(``method = "online"``). A verified path is also a new demonstration: its class comes from the
path (:func:`.demos.avoidance_label`), the model is refitted on the grown set in a background
thread and saved as a new model version (``model-aerial-transport-<config12>-v<n>.npz`` in
``[online] model_dir`` or the cache directory), whose ``extra`` records its provenance: the
version it was derived from, the environment that added the demonstration, when, and the
demonstration count. Requests after the swap (:meth:`OnlineLearner.latest`) are planned with the
new model, so the same or a nearby environment takes the learned path.

Nothing here blocks a caller longer than the OMPL budget: the refit runs in its thread, the
caller keeps the model it had until :meth:`OnlineLearner.latest` returns the new one.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pdmp._checks import check, positive_number
from pdmp._classified import ClassifiedPlanResult, ClassifiedPrimitive
from planner.scenarios.aerial.demos import avoidance_label, plan_demonstration
from planner.scenarios.base import DemoSet

__all__ = ["OnlineSettings", "OnlineLearner", "ModelVersion"]


@dataclasses.dataclass(frozen=True)
class OnlineSettings:
    """``[online]``: the last fallback (module docstring).

    Parameters
    ----------
    enabled : plan online with OMPL when every other fallback fails.
    planner : OMPL planner (``AORRTC``, ``InformedRRTstar``, ``RRTstar``, ``BITstar``).
    budget_s : its time budget per request, seconds.
    sample_dt_s : sample spacing of the timed path (denser than a demonstration's).
    learn : add a verified online path as a demonstration and refit in the background.
    model_dir : where model versions go ("" = the cache directory's ``aerial-online``).
    """

    enabled: bool = True
    planner: str = "AORRTC"
    budget_s: float = 1.0
    sample_dt_s: float = 0.005
    learn: bool = True
    model_dir: str = ""

    def __post_init__(self) -> None:
        from planner.scenarios.aerial.settings import OPTIMAL_PLANNERS

        check(self.planner in OPTIMAL_PLANNERS,
              f"planner: expected one of {list(OPTIMAL_PLANNERS)}, got {self.planner!r}")
        positive_number(self.budget_s, "budget_s")
        positive_number(self.sample_dt_s, "sample_dt_s")


@dataclasses.dataclass(frozen=True)
class ModelVersion:
    """One saved model version: its number, file and provenance (``extra`` of the file)."""

    version: int
    path: Path
    provenance: dict[str, Any]


class OnlineLearner:
    """Online OMPL fallback and background refits for one scenario (module docstring).

    Parameters
    ----------
    scenario : the :class:`planner.scenarios.aerial.scenario.AerialTransport`.
    demos : the demonstrations the current model was learned from.
    primitive : the current model (version 0 unless ``base_version`` says otherwise).
    model_dir : folder of the model versions.
    """

    def __init__(self, scenario: Any, demos: DemoSet, primitive: ClassifiedPrimitive,
                 model_dir: Path) -> None:
        self.scenario = scenario
        self.settings: OnlineSettings = scenario.config.online
        self.model_dir = Path(model_dir)
        self._lock = threading.Lock()
        self._demos = DemoSet(list(demos.envs), list(demos.times), list(demos.positions),
                              list(demos.labels))
        self._primitive = primitive
        self._version = 0
        self._bases: dict[int, int] = {id(primitive): 0}
        self.versions: list[ModelVersion] = []
        self._threads: list[threading.Thread] = []

    # ---------------------------------------------------------------- the model
    def latest(self, primitive: ClassifiedPrimitive | None = None) -> ClassifiedPrimitive:
        """The newest model (``primitive`` itself if it is not one this learner knows)."""
        with self._lock:
            if primitive is not None and id(primitive) not in self._bases:
                return primitive
            return self._primitive

    def wait(self, timeout_s: float | None = None) -> None:
        """Block until every refit started so far has finished (tests, shutdown)."""
        for thread in list(self._threads):
            thread.join(timeout_s)

    # ---------------------------------------------------------------- planning
    def plan(self, env: Mapping[str, Any], learn: bool | None = None
             ) -> ClassifiedPlanResult | None:
        """An OMPL plan of ``env`` from its start, timed and verified (``method = "online"``);
        None when OMPL finds no valid path within the budget. A verified plan is queued as a
        demonstration when ``learn`` (default ``[online] learn``); a plan from where robots
        held mid-course is not one of the family's environments: pass False."""
        started = time.perf_counter()
        scenario = self.scenario
        base = scenario.settings
        demo = dataclasses.replace(
            base.demonstrations, planner=self.settings.planner, budget_s=self.settings.budget_s,
            max_attempts=1, simplify_budget_s=min(base.demonstrations.simplify_budget_s,
                                                  max(0.05, self.settings.budget_s)),
            sample_dt_s=self.settings.sample_dt_s,
            # the timed path must pass the same verification as every plan: keep the accept
            # margin plus one motion-check step (never more than the planner's own margin)
            trajectory_margin_m=max(base.demonstrations.trajectory_margin_m,
                                    min(base.demonstrations.plan_margin_m,
                                        scenario.config.classes.accept_margin_m
                                        + base.demonstrations.motion_resolution_m)))
        world = scenario.world_environment(env)
        world.pop("name", None)
        try:
            plan = plan_demonstration(world, dataclasses.replace(base, demonstrations=demo))
        except RuntimeError:
            return None
        times, states = np.asarray(plan["times"]), np.asarray(plan["states"])
        velocities = np.gradient(states, times, axis=0)
        velocities[0] = velocities[-1] = 0.0
        value = float(scenario.acceptance(env)(states))
        result = ClassifiedPlanResult(
            times=times, positions=states, velocities=velocities, style=np.zeros(0),
            gp_variance=float("nan"), duration_s=float(times[-1]),
            plan_time_ms=(time.perf_counter() - started) * 1e3,
            class_label=scenario.class_of(avoidance_label(
                states, env, base.demonstrations.yaw_threshold_rad), states),
            accepted=value >= 0.0, margin=value, n_checked=1, method="online")
        if result.accepted and (self.settings.learn if learn is None else learn):
            self._learn(dict(env), times, states)
        return result

    # ---------------------------------------------------------------- learning
    def _learn(self, env: dict, times: np.ndarray, states: np.ndarray) -> None:
        label = avoidance_label(states, env,
                                self.scenario.settings.demonstrations.yaw_threshold_rad)
        # the demonstration keeps the demonstrations' own sampling: every `stride`-th sample
        stride = max(1, int(round(self.scenario.settings.demonstrations.sample_dt_s
                                  / self.settings.sample_dt_s)))
        keep = np.unique(np.append(np.arange(0, len(times), stride), len(times) - 1))
        with self._lock:
            base_version = self._version
            demos = DemoSet(self._demos.envs + [env], self._demos.times + [times[keep]],
                            self._demos.positions + [states[keep]], self._demos.labels + [label])
            self._demos = demos
        thread = threading.Thread(target=self._refit, args=(demos, base_version, env),
                                  name="aerial-online-refit", daemon=True)
        self._threads.append(thread)
        thread.start()

    def _refit(self, demos: DemoSet, base_version: int, env: dict) -> None:
        primitive = self.scenario.learn_planner(demos)
        with self._lock:
            if len(demos) < len(self._demos) and base_version < self._version:
                return  # a later refit already holds more demonstrations
            version = self._version + 1
            provenance = {
                "version": version,
                "base_version": base_version,
                "base_model": self.versions[-1].path.name if self.versions else "initial",
                "added_env": json.loads(json.dumps(env)),
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "demos": len(demos),
                "planner": self.settings.planner,
                "budget_s": self.settings.budget_s,
            }
            path = self.model_dir / (f"model-{self.scenario.name}-"
                                     f"{self.scenario.config_hash[:12]}-v{version}.npz")
            self.model_dir.mkdir(parents=True, exist_ok=True)
            self.scenario.save_planner(path, primitive, {"online": provenance})
            self._primitive = primitive
            self._version = version
            self._bases[id(primitive)] = version
            self.versions.append(ModelVersion(version, path, provenance))
