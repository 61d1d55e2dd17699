"""PyBullet's side of `mmgrasp bench --physics`: builds the scene mmgrasp wrote (SpeedScene JSON,
crates/sim/src/speed.rs) in PyBullet 3.2.7, DIRECT mode, its default 50 solver iterations (as the
performance anchor was taken), steps the same open / close / lift / hold schedule at the same time
step, and times a 640 x 480 TinyRenderer frame from the same camera.

    python pybullet_speed.py SCENE.json [RENDER_REPEATS [SOLVER_ITERATIONS]]   -> one JSON line on stdout

Bodies: the table a fixed box; each object one multibody whose base is its first convex piece and
whose other pieces are links on fixed joints (PyBullet builds a convex hull from each piece's
vertices), each piece with the mass mmgrasp computed; the gripper a multibody (the palm, driven along
the path by a fixed constraint to the world, PyBullet's usual stand-in for rapier's kinematic palm:
resetting the base pose each step teleports the fingers and the box slid out) with two prismatic
finger links under velocity control at the closing speed, force-limited to the grip force.
"""

import json
import sys
import time

import pybullet as p


def xyz(v):
    return [float(c) for c in v]


def add_object(o, rgba):
    shapes = [p.createCollisionShape(p.GEOM_MESH, vertices=[xyz(v) for v in part]) for part in o["parts"]]
    # Visual shapes from the same hulls (without them TinyRenderer draws only the table).
    visuals = [
        p.createVisualShape(
            p.GEOM_MESH,
            vertices=[xyz(v) for v in part],
            indices=[int(i) for tri in tris for i in tri],
            rgbaColor=rgba,
        )
        for part, tris in zip(o["parts"], o["part_triangles"])
    ]
    masses = o["part_masses_kg"]
    n = len(shapes) - 1
    body = p.createMultiBody(
        baseMass=masses[0],
        baseCollisionShapeIndex=shapes[0],
        baseVisualShapeIndex=visuals[0],
        basePosition=xyz(o["position_m"]),
        baseOrientation=xyz(o["quaternion_xyzw"]),
        linkMasses=masses[1:],
        linkCollisionShapeIndices=shapes[1:],
        linkVisualShapeIndices=visuals[1:],
        linkPositions=[[0, 0, 0]] * n,
        linkOrientations=[[0, 0, 0, 1]] * n,
        linkInertialFramePositions=[[0, 0, 0]] * n,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[p.JOINT_FIXED] * n,
        linkJointAxis=[[0, 0, 1]] * n,
    )
    for link in range(-1, n):
        p.changeDynamics(body, link, lateralFriction=o["friction"])
    return body


# The palm's mass and the force of the constraint that carries it along the path.
PALM_MASS_KG = 0.5
PALM_DRIVE_N = 500.0


def add_gripper(s):
    palm = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=xyz(s["palm_half_m"]), collisionFramePosition=xyz(s["palm_offset_m"])
    )
    fl, ft, fh = s["finger_size_m"]
    finger = p.createCollisionShape(p.GEOM_BOX, halfExtents=[fl / 2, ft / 2, fh / 2])
    half = (s["opening_m"] + ft) / 2
    body = p.createMultiBody(
        baseMass=PALM_MASS_KG,
        baseCollisionShapeIndex=palm,
        basePosition=xyz(s["palm_position_m"]),
        baseOrientation=xyz(s["palm_quaternion_xyzw"]),
        linkMasses=[s["finger_mass_kg"]] * 2,
        linkCollisionShapeIndices=[finger, finger],
        linkVisualShapeIndices=[-1, -1],
        linkPositions=[[fl / 2, -half, 0], [fl / 2, half, 0]],
        linkOrientations=[[0, 0, 0, 1]] * 2,
        linkInertialFramePositions=[[0, 0, 0]] * 2,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
        linkParentIndices=[0, 0],
        linkJointTypes=[p.JOINT_PRISMATIC] * 2,
        # Positive joint motion closes each finger towards the centre.
        linkJointAxis=[[0, 1, 0], [0, -1, 0]],
    )
    for link in (0, 1):
        p.changeDynamics(body, link, lateralFriction=s["finger_friction"])
        # The fingers never touch each other or the palm (as in rapier's collision groups).
        p.setCollisionFilterPair(body, body, link, -1, 0)
    p.setCollisionFilterPair(body, body, 0, 1, 0)
    drive = p.createConstraint(
        body,
        -1,
        -1,
        -1,
        p.JOINT_FIXED,
        [0, 0, 0],
        [0, 0, 0],
        xyz(s["palm_position_m"]),
        childFrameOrientation=xyz(s["palm_quaternion_xyzw"]),
    )
    p.changeConstraint(drive, maxForce=PALM_DRIVE_N)
    return body, drive


def main():
    scene = json.load(open(sys.argv[1]))
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    iterations = int(sys.argv[3]) if len(sys.argv) > 3 else None
    p.connect(p.DIRECT)
    if iterations is not None:
        p.setPhysicsEngineParameter(numSolverIterations=iterations)
    p.setGravity(0, 0, -scene["gravity_m_s2"])
    p.setTimeStep(scene["dt_s"])
    table = p.createCollisionShape(p.GEOM_BOX, halfExtents=xyz(scene["table_half_m"]))
    table_visual = p.createVisualShape(p.GEOM_BOX, halfExtents=xyz(scene["table_half_m"]), rgbaColor=[0.6, 0.5, 0.4, 1])
    t = p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=table,
        baseVisualShapeIndex=table_visual,
        basePosition=xyz(scene["table_centre_m"]),
    )
    p.changeDynamics(t, -1, lateralFriction=scene["table_friction"])
    bodies = [add_object(o, [0.2 + 0.07 * i, 0.5, 0.8 - 0.06 * i, 1]) for i, o in enumerate(scene["objects"])]
    gripper, drive = add_gripper(scene)
    z0 = p.getBasePositionAndOrientation(bodies[0])[0][2]
    opened, closing, lifting, holding = scene["schedule"]
    steps = opened + closing + lifting + holding
    start = xyz(scene["palm_position_m"])
    q = xyz(scene["palm_quaternion_xyzw"])
    for link in (0, 1):
        p.setJointMotorControl2(gripper, link, p.VELOCITY_CONTROL, targetVelocity=0, force=scene["grip_force_n"])
    t0 = time.perf_counter()
    for i in range(steps):
        if i == opened:
            for link in (0, 1):
                p.setJointMotorControl2(
                    gripper,
                    link,
                    p.VELOCITY_CONTROL,
                    targetVelocity=scene["closing_speed_m_s"],
                    force=scene["grip_force_n"],
                )
        if opened + closing <= i < opened + closing + lifting:
            up = scene["lift_m"] * (i + 1 - opened - closing) / lifting
            p.changeConstraint(
                drive, jointChildPivot=[start[0], start[1], start[2] + up], jointChildFrameOrientation=q, maxForce=PALM_DRIVE_N
            )
        p.stepSimulation()
    seconds = time.perf_counter() - t0
    rise = p.getBasePositionAndOrientation(bodies[0])[0][2] - z0

    # The render: the same camera, TinyRenderer, RGB + depth + segmentation.
    cam = scene["camera"]
    w, h = cam["width"], cam["height"]
    view = p.computeViewMatrix(xyz(cam["eye_m"]), xyz(cam["target_m"]), xyz(cam["up"]))
    proj = p.computeProjectionMatrixFOV(cam["fov_y_deg"], w / h, 0.05, 3.0)
    best = float("inf")
    for _ in range(repeats):
        r0 = time.perf_counter()
        _, _, _, _, seg = p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER)
        best = min(best, (time.perf_counter() - r0) * 1e3)
    seen = sorted({int(v) for v in (seg.flatten() if hasattr(seg, "flatten") else seg)} - {-1})
    print(
        json.dumps(
            {
                "engine": "pybullet 3.2.7",
                "solver_iterations": iterations or 50,
                "steps": steps,
                "seconds": seconds,
                "steps_per_s": steps / seconds,
                "rise_m": rise,
                "held": rise >= scene["held_rise_m"],
                "render_ms": best,
                # Bodies in the segmentation image (table 0, objects 1..): the render saw the scene.
                "rendered_bodies": len(seen),
            }
        )
    )


if __name__ == "__main__":
    main()
