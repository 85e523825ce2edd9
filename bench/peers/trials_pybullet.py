"""The `tug` grasp trial in PyBullet on peer_bench's scenes: a 5 cm cube alone, and one
top-down grasp per object of the 15-object clutter scene (the same convex parts, poses,
masses and grasps as ours). The same phases and parameters as graspforge's trial: settle,
approach from `pregrasp_offset` back (collided if a gripper part penetrates more than 5 mm),
close until the fingers stall, lift `lift_height`, then five `tug_duration` pulls at
`tug_g` x the target's weight; a trial ends as soon as its outcome is decided. With
`grip_compliance` > 0 (graspforge's shared-travel hold), once both fingers touch something both
are position-controlled to one shared travel, advancing at the closing speed and at most the
compliance past their mean travel. PyBullet's position motors are velocity constraints, not
springs, so here the hold squeezes at the force limit and keeps the pair within the compliance
of one travel. PyBullet's
defaults otherwise (50 solver iterations), at our time step. The scene is built once and
each trial starts from restoreState, as a careful PyBullet user would. Prints JSON.

    python bench/peers/trials_pybullet.py DIR [--reps 3]
"""
import json
import os
import tempfile

import numpy as np
import pybullet as pb

from common import args, median_secs


def rotate(q, v):
    return np.array(pb.rotateVector(q, v)) if hasattr(pb, "rotateVector") else np.array(
        pb.multiplyTransforms([0, 0, 0], q, v, [0, 0, 0, 1])[0])


class World:
    def __init__(self, meta, arr, which):
        self.c = pb.connect(pb.DIRECT)
        tr = meta["trial"]
        self.tr = tr
        pb.setTimeStep(tr["dt"], physicsClientId=self.c)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.c)
        h = tr["table_half"]
        tcs = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[h, h, 0.01], physicsClientId=self.c)
        self.table = pb.createMultiBody(0, tcs, basePosition=[0, 0, -0.01], physicsClientId=self.c)
        pb.changeDynamics(self.table, -1, lateralFriction=tr["table_friction"], physicsClientId=self.c)
        self.bodies = {}
        if which == "single":
            s = tr["single"]
            cs = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s["half"]] * 3, physicsClientId=self.c)
            b = pb.createMultiBody(s["mass"], cs, basePosition=[0, 0, s["half"]], physicsClientId=self.c)
            pb.changeDynamics(b, -1, lateralFriction=s["friction"], physicsClientId=self.c)
            self.bodies[1] = b
        else:
            hv, hr, bodies = arr("trial_hull_vertices"), arr("trial_hull_ranges"), arr("trial_bodies")
            tmp = tempfile.mkdtemp()
            for bi, row in enumerate(bodies):
                # Each convex part as an OBJ file (PyBullet takes a dynamic mesh's convex
                # hull; the fan of faces only makes the file parse).
                files = []
                for k, (b, v0, n) in enumerate(r for r in hr if r[0] == bi):
                    f = os.path.join(tmp, f"b{bi}_h{k}.obj")
                    with open(f, "w") as fh:
                        for v in hv[v0:v0 + n]:
                            fh.write(f"v {v[0]:.7f} {v[1]:.7f} {v[2]:.7f}\n")
                        for j in range(2, n):
                            fh.write(f"f 1 {j} {j + 1}\n")
                    files.append(f)
                cs = pb.createCollisionShapeArray(
                    [pb.GEOM_MESH] * len(files), fileNames=files, physicsClientId=self.c)
                b = pb.createMultiBody(float(row[7]), cs, basePosition=row[0:3].tolist(),
                                       baseOrientation=row[3:7].tolist(), physicsClientId=self.c)
                pb.changeDynamics(b, -1, lateralFriction=tr["friction"], physicsClientId=self.c)
                self.bodies[int(row[8])] = b
        # The gripper: palm boxes as the base, the two fingers on prismatic joints along
        # their closing directions; the palm follows a fixed constraint moved each step.
        palm = tr["palm"][0]
        pcs = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=palm["half"],
                                      collisionFramePosition=palm["centre"], physicsClientId=self.c)
        fcs = [pb.createCollisionShape(pb.GEOM_BOX, halfExtents=f["half"], physicsClientId=self.c)
               for f in tr["fingers"]]
        self.g = pb.createMultiBody(
            1.0, pcs, basePosition=[0, 0, 5],
            linkMasses=[tr["finger_mass"]] * 2, linkCollisionShapeIndices=fcs,
            linkVisualShapeIndices=[-1, -1],
            linkPositions=[f["centre"] for f in tr["fingers"]],
            linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0]] * 2,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 0], linkJointTypes=[pb.JOINT_PRISMATIC] * 2,
            linkJointAxis=[f["closing"] for f in tr["fingers"]], physicsClientId=self.c)
        for j in (-1, 0, 1):
            pb.changeDynamics(self.g, j, lateralFriction=tr["finger_friction"], physicsClientId=self.c)
        for j in (0, 1):
            pb.setJointMotorControl2(self.g, j, pb.VELOCITY_CONTROL, force=0, physicsClientId=self.c)
        self.fix = pb.createConstraint(self.g, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                       [0, 0, 5], physicsClientId=self.c)
        self.state = pb.saveState(physicsClientId=self.c)

    def step(self):
        pb.stepSimulation(physicsClientId=self.c)
        self.steps += 1

    def finger_states(self):
        return [pb.getJointState(self.g, j, physicsClientId=self.c)[:2] for j in (0, 1)]

    def drive(self, squeeze):
        """Set the fingers' motors for this step: independent velocity motors, or once both
        fingers touch something (with `grip_compliance` > 0) one shared travel target."""
        tr, c = self.tr, self.c
        eps = tr.get("grip_compliance", 0.0)
        mean = sum(s[0] for s in self.finger_states()) / 2
        if eps > 0 and self.hold is None and all(
                len(pb.getContactPoints(bodyA=self.g, linkIndexA=j, physicsClientId=c)) > 0 for j in (0, 1)):
            self.hold = mean
        if self.hold is None:
            for j in (0, 1):
                pb.setJointMotorControl2(self.g, j, pb.VELOCITY_CONTROL, targetVelocity=tr["closing_speed"],
                                         force=squeeze, physicsClientId=c)
            return
        self.hold = min(self.hold + tr["closing_speed"] * tr["dt"], mean + eps, tr["stroke"])
        for j in (0, 1):
            pb.setJointMotorControl2(self.g, j, pb.POSITION_CONTROL, targetPosition=self.hold,
                                     force=squeeze, physicsClientId=c)

    def touching(self, target):
        on = [len(pb.getContactPoints(self.g, target, j, -1, physicsClientId=self.c)) > 0 for j in (0, 1)]
        return on

    def trial(self, target, pos, quat):
        tr, c = self.tr, self.c
        pb.restoreState(self.state, physicsClientId=c)
        self.steps = 0
        self.hold = None
        b = self.bodies[target]
        dt = tr["dt"]
        for _ in range(int(np.ceil(tr["settle_time"] / dt))):
            self.step()
        back = rotate(quat, [0, 0, tr["pregrasp_offset"]])
        start = np.array(pos) + back
        pb.resetBasePositionAndOrientation(self.g, start.tolist(), quat, physicsClientId=c)
        for j in (0, 1):
            pb.resetJointState(self.g, j, 0.0, physicsClientId=c)
        n = max(1, int(np.ceil(tr["pregrasp_offset"] / (tr["approach_speed"] * dt))))
        for i in range(1, n + 1):
            at = start + (np.array(pos) - start) * i / n
            pb.changeConstraint(self.fix, at.tolist(), quat, maxForce=1000, physicsClientId=c)
            self.step()
            if any(p[8] < -0.005 for p in pb.getContactPoints(self.g, physicsClientId=c)):
                return "collided"
        z0 = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0][2]
        m = pb.getDynamicsInfo(b, -1, physicsClientId=c)[0]
        squeeze = min(tr["finger_force"], tr["grip_force_per_weight"] * 9.81 * m)
        stalled, stall_steps = 0, int(np.ceil(0.05 / dt))
        for _ in range(int(np.ceil(tr["close_timeout"] / dt))):
            self.drive(squeeze)
            self.step()
            st = [pb.getJointState(self.g, j, physicsClientId=c) for j in (0, 1)]
            if all(s[0] >= tr["stroke"] - 1e-4 for s in st):
                break
            stalled = stalled + 1 if all(abs(s[1]) < 0.002 for s in st) else 0
            if stalled >= stall_steps:
                break
        if not any(self.touching(b)):
            return "empty"
        n = max(1, int(np.ceil(tr["lift_height"] / (tr["lift_speed"] * dt))))
        loose = 0
        for i in range(1, n + 1):
            at = np.array(pos) + np.array([0, 0, tr["lift_height"] * i / n])
            pb.changeConstraint(self.fix, at.tolist(), quat, maxForce=1000, physicsClientId=c)
            self.drive(squeeze)
            self.step()
            loose = 0 if any(self.touching(b)) else loose + 1
            if loose * dt > 0.1:
                return "slipped"
        z1 = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0][2]
        if tr["lift_height"] - (z1 - z0) > tr["rise_tolerance"] or not all(self.touching(b)):
            return "slipped"
        for d in ([0, 0, 1], [0, 2, 1], [0, -2, 1], [2, 0, 1], [-2, 0, 1]):
            f = np.array(d, dtype=float) / np.linalg.norm(d) * tr["tug_g"] * 9.81 * m
            for _ in range(int(np.ceil(tr["tug_duration"] / dt))):
                pos_b = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0]
                pb.applyExternalForce(b, -1, f.tolist(), pos_b, pb.WORLD_FRAME, physicsClientId=c)
                self.drive(squeeze)
                self.step()
                if not any(self.touching(b)):
                    return "dropped"
            if not all(self.touching(b)):
                return "dropped"
        z2 = pb.getBasePositionAndOrientation(b, physicsClientId=c)[0][2]
        return "success" if z2 - z0 >= tr["lift_height"] - tr["rise_tolerance"] else "slipped"


def main():
    a, meta, arr = args(3)
    clutter = World(meta, arr, "clutter")
    grasps = arr("trial_grasps")
    outcomes, steps = {}, 0
    for g in grasps:
        o = clutter.trial(int(g[0]), g[1:4].tolist(), g[4:8].tolist())
        outcomes[o] = outcomes.get(o, 0) + 1
        steps += clutter.steps
    sec = median_secs(a.reps, lambda: [clutter.trial(int(g[0]), g[1:4].tolist(), g[4:8].tolist()) for g in grasps])
    single = World(meta, arr, "single")
    s = meta["trial"]["single"]
    q = grasps[0][4:8].tolist()
    one = single.trial(1, s["grasp"], q)
    sec1 = median_secs(a.reps, lambda: single.trial(1, s["grasp"], q))
    print(json.dumps({
        "peer": "PyBullet " + str(pb.getAPIVersion()),
        "trials": {"clutter_trials": len(grasps), "clutter_ms_per_trial": sec * 1e3 / len(grasps),
                   "clutter_steps_per_trial": steps / len(grasps), "clutter_outcomes": outcomes,
                   "single_ms": sec1 * 1e3, "single_steps": single.steps, "single_outcome": one},
    }))


if __name__ == "__main__":
    main()
