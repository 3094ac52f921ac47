"""The robosuite anchor of `scripts/bench.sh`: NutAssemblySquare (Panda, default OSC_POSE
controller, 20 Hz control, 0.002 s physics step = 25 mj_step per control step, no rendering,
no camera observations) stepped from Python with a fixed action, and a bare `mujoco.mj_step`
loop on robosuite's own compiled model for the same number of physics steps.

    python robosuite_square.py --steps 1000 --repeats 3

Prints one JSON line: control steps/s of env.step (median, min, max), bare mj_step loop in
control-step equivalents/s, and the physics steps counted on both sides.
"""

import argparse
import json
import resource
import time

import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    import mujoco
    import robosuite

    env = robosuite.make(
        "NutAssemblySquare",
        robots="Panda",
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        use_object_obs=True,
        control_freq=20,
        horizon=10**9,
        ignore_done=True,
    )
    env.reset()
    model = env.sim.model._model
    substeps = int(round(1.0 / (env.control_freq * model.opt.timestep)))
    low, high = env.action_spec
    action = np.zeros_like(low)
    action[2] = -0.2  # move down a little, gripper open: contacts come and go like ours
    env_rates, bare_rates, physics = [], [], []
    for _ in range(20):  # warm-up (numba-compiled controller code)
        env.step(action)
    for r in range(args.repeats):
        env.reset()  # hard reset: robosuite builds a new MjSim, so read model and data again
        model, data = env.sim.model._model, env.sim.data._data
        before = data.time
        t0 = time.perf_counter()
        for _ in range(args.steps):
            env.step(action)
        env_rates.append(args.steps / (time.perf_counter() - t0))
        physics.append(int(round((data.time - before) / model.opt.timestep)))
        env.reset()
        model, data = env.sim.model._model, env.sim.data._data
        n = args.steps * substeps
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data)
        bare_rates.append(args.steps / (time.perf_counter() - t0))
    env_rates.sort()
    bare_rates.sort()
    print(json.dumps(dict(
        env_median=env_rates[len(env_rates) // 2], env_min=env_rates[0], env_max=env_rates[-1],
        bare_median=bare_rates[len(bare_rates) // 2], bare_min=bare_rates[0], bare_max=bare_rates[-1],
        control_steps=args.steps, repeats=args.repeats, substeps=substeps, timestep=model.opt.timestep,
        physics_steps_per_repeat=physics, nq=model.nq, nv=model.nv, ngeom=model.ngeom,
        robosuite=robosuite.__version__, mujoco=mujoco.__version__,
        max_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    )))


if __name__ == "__main__":
    main()
