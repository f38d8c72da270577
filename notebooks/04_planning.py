# %% [markdown]
# # 04 — Planning in a custom scene
#
# The planner strings generated primitives together with the paper's Algorithm 1, in a scene
# the user writes by hand (TOML or JSON). It never imports the robot: it receives the
# numpy callables `is_valid`, `check_motion` and `ee_position` built by
# `bayeskino.robot.make_validity` for the Gen3 and the scene.

# %%
import os

SMOKE = os.environ.get("BAYESKINO_SMOKE") == "1"
OUT = os.environ.get("BAYESKINO_NOTEBOOK_OUT", "runs/notebooks")
# stage artifacts shared by every smoke run (the tests, the notebooks and the figure scripts)
CACHE = os.environ.get("BAYESKINO_SMOKE_CACHE", "runs/ci-smoke") + "/quick/stages" if SMOKE else None

# %% [markdown]
# First the learned stages: demonstrations → HSMM per slice → CNMP libraries → sample spaces
# (`evaluate=False` skips the 100 trials). The quick profile keeps this to about a minute.

# %%
from bayeskino.pipeline import PipelineConfig, run

config = PipelineConfig.quick("quick") if SMOKE else PipelineConfig(name="nb04")
result = run(None, config, seed=0, out_dir=f"{OUT}/nb04", evaluate=False, progress=False, cache_dir=CACHE)
for s, space in result.spaces.items():
    print(
        f"{s:5s}: {len(space.states)} primitive types, {space.p_next.shape[2]} variants, "
        f"finishing states {space.finishing_states.tolist()}"
    )

# %% [markdown]
# A scene file: the bartender table plus two spheres of our own.

# %%
from pathlib import Path

from bayeskino.scenes import load_scene

scene_file = Path(OUT) / "my_scene.toml"
scene_file.parent.mkdir(parents=True, exist_ok=True)
scene_file.write_text("""
name = "two spheres"
table = true

[[obstacles]]
kind = "sphere"
center = [0.45, -0.05, 0.45]
radius = 0.07

[[obstacles]]
kind = "sphere"
center = [0.35, 0.25, 0.30]
radius = 0.06
""")
scene = load_scene(scene_file)
print(scene.name, [o.name for o in scene.obstacles])

# %% [markdown]
# The bartender task: rest → bottle (pick), bottle → tray with the shake (place),
# tray → rest (reset), each slice with its own sample space, chained.

# %%
import numpy as np

from bayeskino.containers import PlannerConfig
from bayeskino.planning import plan_task
from bayeskino.robot import make_validity

# what the evaluation plans from: the robot, the demonstrations' mean start posture and goals
spec, goals, start_q = result.task.spec, dict(result.task.goals), result.task.start_q
demos = result.demos
is_valid, check_motion, ee_position = make_validity(spec, scene, margin=0.01, step=0.02)
planner = PlannerConfig(node_selection="informed", postprocess="shortcut")
task = plan_task(
    start_q,
    goals,
    result.spaces,
    result.libraries,
    is_valid=is_valid,
    check_motion=check_motion,
    ee_position=ee_position,
    config=planner,
    seed=1,
    tolerance=0.05,
    attempts=3,
)
for p in task.plans:
    print(
        f"{p.slice_name:5s} {p.status.value:8s} types {p.states.tolist()}  {p.num_iterations} iterations, "
        f"{p.tree.size} nodes, {p.time_s:.2f} s, goal distance {p.goal_distance * 100:.1f} cm"
    )

# %% [markdown]
# Timing: each primitive lasts as long as the posterior of its HSMM state's duration says;
# the trajectory is slowed where the Gen3's velocity or acceleration limits would be
# exceeded. `durations="draw"` (what the evaluation uses) samples every primitive's duration
# from the duration distribution of the posterior draw whose transition matrix the plan's tree
# used (`Plan.posterior_draw`); `"mean"` is the point estimate, the predictive mean given the
# reference segmentation.

# %%
from bayeskino.timing import plan_durations, time_plan

if task.success:
    traj = time_plan(task, result.posteriors, spec, durations="draw", seed=1)
    print(f"{traj.duration:.1f} s at {1 / np.median(np.diff(traj.t)):.0f} Hz, limits ok: {traj.limits_ok}")
    print("max |qd| / limit:", np.round(np.abs(traj.qd).max(0) / spec.qd_max, 2))

# %% [markdown]
# The posterior durations of the plan's primitives (every slice plan with primitives, solved or
# not): 200 timing seeds of the plan's own draw (5-50-95 %), the point estimate, and the
# demonstrated (reference) segments of the same state, the ones the primitive was learnt from.
# `from draw` is the share of seeds whose duration came from the draw; the rest fell back to the
# reference predictive because the draw segments the state otherwise than the reference.

# %%
seeds = range(20 if SMOKE else 200)
print("slice  state draw   sampled 5-50-95 % (s)   mean (s)  demonstrated (s)      from draw")
for p in (p for p in task.plans if p.nodes.size):
    post = result.posteriors[p.slice_name]
    runs = [plan_durations(p, post, durations="draw", seed=k) for k in seeds]
    d = np.stack([r[0] for r in runs])
    src = np.stack([r[1] for r in runs])
    point, _ = plan_durations(p, post, durations="mean")
    for m, s in enumerate(p.states):
        ref = [(g.stop - g.start) * post.dt for g in post.reference if g.state == s]
        lo, med, hi = np.percentile(d[:, m], [5, 50, 95])
        print(
            f"{p.slice_name:5s}  {int(s):5d} {p.posterior_draw:4d}   {lo:5.2f} {med:5.2f} {hi:5.2f}"
            f"          {point[m]:5.2f}     {min(ref):.2f}-{max(ref):.2f} (n={len(ref)})   {src[:, m].mean():.0%}"
        )

# %% [markdown]
# How safe is the plan when the arm executes it with the CNMP's own uncertainty? Each variant
# carries its calibrated predictive σ (`Variant.std`); the deviation model of
# `bayeskino.planning.chance` shifts a whole primitive by σ(s) ⊙ z with one z ~ N(0, I) per
# primitive. Below: the collision frequency of 200 sampled executions of each primitive (exact
# checker, obstacles and table within the planner's 1 cm margin), and what the chance constraint
# decides for it at ε = 0.05
# (`PlannerConfig(chance_epsilon=0.05)` makes the planner accept only such primitives; the
# evaluation keeps ε = 1, the plain check: docs/evaluation.md, *Chance constraint*).

# %%
from bayeskino.planning.chance import ChanceConstraint, std_table
from bayeskino.robot import CollisionChecker

checker = CollisionChecker(spec, scene, margin=0.01, self_collision=False)  # what the planner's check counts
rng = np.random.default_rng(0)
print("slice  state  sampled collisions   ε = 0.05 check")
for p in (p for p in task.plans if p.nodes.size):
    lib, space = result.libraries[p.slice_name], result.spaces[p.slice_name]
    chance = ChanceConstraint(
        std_table(space, lib), 0.05, is_valid.chance_clearance, planner.waypoint_step, 64, 0.95,
        np.random.default_rng(1), is_valid.chance_clearance.lever_arms,
    )  # fmt: skip
    for m, (state, variant) in enumerate(zip(p.states, p.variants, strict=True)):
        rows = p.q[p.segment_bounds[m] : p.segment_bounds[m + 1] + 1]
        sd = lib.variants_of(int(state))[int(variant)].std
        z = rng.standard_normal((200, rows.shape[1]))
        hit = checker.in_collision((rows[None] + sd[None] * z[:, None]).reshape(-1, rows.shape[1]))
        freq = hit.reshape(200, -1).any(axis=1).mean()
        col = int(np.flatnonzero((space.states[space.variant_state] == state) & (space.variant_index == variant))[0])
        verdict = chance.check(rows[0], col, rows - rows[0])
        how = "certified" if verdict.certified else f"{verdict.collisions}/{verdict.samples} drawn paths collide"
        decision = "accept" if verdict.accepted else "reject"
        print(f"{p.slice_name:5s}  {int(state):5d}  {freq:6.1%}               {decision} ({how})")

# %% [markdown]
# The generated end-effector path (blue) beside the demonstrations (green):

# %%
from bayeskino.kinematics import ee_pose
from bayeskino.viz.plans import PlanPanel, plot_plan_grid

spheres = np.array([[*o.position, o.size[0]] for o in scene.obstacles])
panel = PlanPanel(
    [ee_position(p.q) for p in task.plans],
    [ee_pose(spec, d.q)[:, :3, 3] for d in demos.demos],
    spheres=spheres,
    goals=np.stack(list(goals.values())),
    title=scene.name,
)
fig = plot_plan_grid([panel], ncols=1, panel_size=5.0)
