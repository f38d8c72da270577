# %% [markdown]
# # 06 — Real recordings: from a BVH motion-capture file to a plan
#
# The paper records a person in a Perception Neuron IMU suit, exports the skeleton from Axis
# Studio as BVH, and computes Gen3 joint angles from the elbow, wrist and palm positions by
# inverse kinematics, the human arm modelled with the Gen3's structure (section III). This
# notebook walks that path with bayeskino:
#
# 1. read a BVH file (hierarchy, channel orders, centimetres, the leading T-pose frame);
# 2. take the arm's key points by forward kinematics of the skeleton;
# 3. retarget them to the Gen3 (scaled links, mounting transform, multi-point IK);
# 4. turn the recordings into a `DemoSet`, and go on as with any demonstrations: primitives,
#    then the HSMM, sample spaces and a plan.
#
# No recording is downloaded: the notebook writes its own BVH files — a person whose right arm
# moves like the synthetic bartender demonstrations — so we also know the true joint angles.
# With your own Axis Studio export, start at step 1 with its path (or run
# `bayeskino demos --from-bvh take1.bvh --from-bvh take2.bvh --out demos.npz`).

# %%
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"
NUM_DEMOS = 3 if SMOKE else 5
RATE_HZ = 20.0 if SMOKE else 50.0
CNMP_STEPS = 150 if SMOKE else 1500
PLAN = not SMOKE or os.environ.get("BAYESKINO_NOTEBOOK_PLAN") == "1"

# %% [markdown]
# ## Writing the recordings
#
# `human_arm_bvh` is the inverse of retargeting: it builds an Axis-Studio-like skeleton (root
# with six channels, every other joint `Yrotation Xrotation Zrotation`, offsets in cm, a T-pose
# first frame) whose upper arm, forearm and hand point along the Gen3's shoulder → elbow →
# wrist → palm directions, with the person's own segment lengths.

# %%
import tempfile
from pathlib import Path

import numpy as np

from bayeskino.demos import make_bartender_demos
from bayeskino.demos.bvh import write_bvh
from bayeskino.demos.synthetic_bvh import human_arm_bvh

truth = make_bartender_demos(NUM_DEMOS, seed=0, rate_hz=RATE_HZ)
folder = Path(os.environ.get("BAYESKINO_NOTEBOOK_OUT", tempfile.mkdtemp()))
paths = []
for n, d in enumerate(truth.demos):
    joints, motion = human_arm_bvh(d.q, human_lengths=(0.29 + 0.01 * n, 0.25, 0.085))
    paths.append(folder / f"take{n + 1}.bvh")
    write_bvh(paths[-1], joints, motion, frame_time=d.dt)
print([p.name for p in paths], f"{paths[0].stat().st_size / 1e3:.0f} kB each")
print("\n".join(paths[0].read_text().splitlines()[:12]))

# %% [markdown]
# ## 1–2. Reading a BVH file and finding the arm
#
# The reader checks the file line by line (a malformed file raises `BVHError` naming the line),
# infers the unit from the skeleton's size (Axis Studio writes cm), and drops a leading rest
# frame. The arm is found by name: `RightShoulder`/`RightArm`/`RightForeArm`/`RightHand` and
# the usual variants (`RightCollar`, `RightUpArm`, `RightLowArm`, `mixamorig:`…), hanging from
# `Spine2` or `Spine3`.

# %%
from bayeskino.demos.bvh import arm_keypoints, find_arm_chain, read_bvh

rec = read_bvh(paths[0])
chain = find_arm_chain(rec, "right")
print(f"{rec.num_frames} frames at {1 / rec.frame_time:.0f} Hz, {rec.scale} m per unit")
print("leading T-pose frame dropped:", rec.dropped_tpose)
print("arm:", [rec.joint_names[i] for i in (chain.torso, chain.clavicle, chain.shoulder, chain.elbow, chain.wrist)])
print("rotation order of the elbow:", rec.joints[chain.elbow].rotation_order)
kp = arm_keypoints(rec, "right")
print("upper arm, forearm lengths (m):", np.round(np.median(np.linalg.norm(kp.elbow - kp.shoulder, axis=1)), 3),
      np.round(np.median(np.linalg.norm(kp.wrist - kp.elbow, axis=1)), 3))  # fmt: skip

# %% [markdown]
# ## 3. Retargeting
#
# The key points are taken relative to the shoulder and the torso, scaled segment by segment
# to the Gen3's lengths (shoulder → elbow 0.421 m, elbow → wrist centre 0.315 m, wrist → tool
# 0.287 m), mounted on the robot by `RetargetConfig.mounting`, and solved frame by frame by a
# weighted damped least-squares over the elbow, wrist, palm and palm-side points, warm-started
# from the previous frame. The first frame picks, among the Gen3's aliased branches, the one
# nearest `q_preferred` (here the bartender's rest posture).

# %%
from bayeskino.demos import REST_Q
from bayeskino.demos.retarget import KEYPOINT_NAMES, RetargetConfig, retarget

config = RetargetConfig(q_preferred=tuple(REST_Q), smoothing=0.0)
res = retarget(kp, config, seed=0)
for name, r in zip(KEYPOINT_NAMES, res.residuals.T, strict=True):
    print(f"{name:9s} residual: median {np.median(r) * 1e3:.2f} mm, worst {r.max() * 1e3:.2f} mm")
err = np.abs(res.q - truth.demos[0].q)
print("joint error vs the true angles (rad):", np.round(err.max(axis=0), 4))

# %% [markdown]
# ## 4. A DemoSet from the recordings, cut at its goal points
#
# `demos_from_bvh` does steps 1–3 for every file. Recordings carry no task slices or goals.
# The paper cuts each demonstration "based on the significant goal points of the
# demonstration, i.e., the bottle position and the tray position" into picking, placing and
# resetting; `slice_by_goals` does that from the tool path (forward kinematics of the
# retargeted angles): the pick slice ends where the tool leaves its stop at the bottle (within
# `capture_radius` of the point), the place slice where it leaves the tray, reset is the rest.
# The points are the tool (TCP) positions in the robot base frame, m — here the nominal task
# geometry; with your own workcell, measure them, or let `guess_goals` propose them from where
# the demonstrations stop (`bayeskino demos --from-bvh ... --bottle X,Y,Z --tray X,Y,Z` or
# `--slice-by-goals` does the same on the command line).

# %%
from bayeskino.demos import bartender_task
from bayeskino.demos.retarget import demos_from_bvh
from bayeskino.demos.slicing import find_goal_cuts, guess_goals, slice_by_goals

recorded, results = demos_from_bvh(paths, seed=0, rate_hz=RATE_HZ)
print(len(recorded), "demonstrations,", recorded.rate_hz, "Hz, joints", recorded.joint_names)
print("slices:", dict(recorded.slices), "goals:", dict(recorded.goals))
goal_points = {k: bartender_task().goals[k] for k in ("bottle", "tray")}
print("guessed from the stops:", {k: np.round(v, 3) for k, v in guess_goals(recorded).items()})
print("nominal:               ", {k: np.round(v, 3) for k, v in goal_points.items()})
demos = slice_by_goals(recorded, goal_points)
for c, d, s1, s2 in zip(
    find_goal_cuts(recorded, goal_points), truth.demos, truth.slices["pick"], truth.slices["place"], strict=True
):
    print(
        f"{c.demo_id}: pick ends {(c.pick_stop - s1[1]) * d.dt:+.2f} s, place {(c.place_stop - s2[1]) * d.dt:+.2f} s "
        f"from the truth; tool {c.bottle_distance * 1e3:.0f} mm / {c.tray_distance * 1e3:.0f} mm from the points"
    )
print(
    "worst joint error over all takes (rad):",
    max(float(np.abs(a.q - b.q).max()) for a, b in zip(demos.demos, truth.demos, strict=True)),
)

# %% [markdown]
# ## Primitives from the recordings
#
# A recording has no phase labels; the HSMM below finds the segments. Because these takes were
# made from synthetic demonstrations we do know the phases, and with them the primitives stage
# can run on its own (`posterior_from_labels` turns the labels into a one-draw posterior).

# %%
import dataclasses

import torch

from bayeskino import primitives
from bayeskino.containers import CNMPConfig

torch.set_num_threads(1)
labelled = dataclasses.replace(
    demos,
    demos=tuple(dataclasses.replace(r, phase=s.phase) for r, s in zip(demos.demos, truth.demos, strict=True)),
    phase_names=truth.phase_names,
)
posterior = primitives.posterior_from_labels(labelled, "pick")
library = primitives.build_library(
    labelled, posterior, CNMPConfig(steps=CNMP_STEPS), seed=0, num_variants=5, on_few="drop", progress=False
)
print("pick: primitive types", library.states, "instances", library.num_instances)

# %% [markdown]
# ## The HSMM, sample spaces and a plan
#
# `bayeskino.pipeline.run` fits one HSMM per slice of the sliced recordings (no labels used),
# builds the libraries and the sample spaces; `bayeskino.planning.plan_task` then strings
# primitives together from the recordings' mean start posture to the goal points they reached
# (`demos.goals`: bottle, tray, rest). (Skipped in smoke mode; set `BAYESKINO_NOTEBOOK_PLAN=1`
# to run it.)

# %%
if PLAN:
    from bayeskino.containers import PlannerConfig, Scene
    from bayeskino.kinematics import gen3_spec
    from bayeskino.pipeline import PipelineConfig, run
    from bayeskino.planning import plan_task
    from bayeskino.robot import make_validity
    from bayeskino.scenes import bartender_table

    result = run(demos, PipelineConfig.quick(), seed=0, out_dir=folder / "run", progress=False, evaluate=False)
    is_valid, check_motion, ee_position = make_validity(gen3_spec(), Scene((), bartender_table(), "bartender"))
    goals = {
        s: np.mean(np.asarray(demos.goals[g]), axis=0)
        for s, g in (("pick", "bottle"), ("place", "tray"), ("reset", "rest"))
        if g in demos.goals
    }
    task_plan = plan_task(
        np.mean([d.q[0] for d in demos.demos], axis=0), goals, result.spaces, result.libraries,
        is_valid=is_valid, check_motion=check_motion, ee_position=ee_position, config=PlannerConfig(), seed=0,
    )  # fmt: skip
    print(task_plan)
