"""Bare YADE throughput: Hertz-Mindlin deposition of N spheres in a box.

Usage: /usr/bin/python3 throughput.py N STEPS THREADS   -> prints particle-steps per second
"""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "yade_scripts"))
import contact  # noqa: E402

n, steps, threads = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
ns = contact.boot(threads)
from yade import pack, utils  # noqa: E402

O = ns["O"]
O.reset()
mat = O.materials.append(ns["FrictMat"](young=2.7e7, poisson=0.35, density=2650, frictionAngle=0.5))
side = (n * 1.2e-7 / 0.3) ** (1 / 3)
O.bodies.append(utils.aabbWalls([(0, 0, 0), (side, side, 3 * side)], thickness=0.01, material=mat))
sp = pack.SpherePack()
sp.makeCloud((0, 0, 0), (side, side, 3 * side), rMean=0.003, rRelFuzz=0.2, num=n, seed=1)
sp.toSimulation(material=mat)
O.engines = [ns["ForceResetter"](), ns["InsertionSortCollider"]([ns["Bo1_Sphere_Aabb"](), ns["Bo1_Box_Aabb"]()]),
             ns["InteractionLoop"]([ns["Ig2_Sphere_Sphere_ScGeom"](), ns["Ig2_Box_Sphere_ScGeom"]()],
                                   [ns["Ip2_FrictMat_FrictMat_MindlinPhys"](betan=0.2, betas=0.2)],
                                   [ns["Law2_ScGeom_MindlinPhys_Mindlin"]()]),
             ns["NewtonIntegrator"](damping=0.0, gravity=(0, 0, -9.81))]
O.dt = 0.25 * contact.rayleigh_dt(0.0024, 2650, 1e7, 0.35)
O.run(2000, True)  # the cloud falls into contact
t0 = time.time()
O.run(steps, True)
print(n * steps / (time.time() - t0))
