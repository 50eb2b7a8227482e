"""In process, no server: IK of a circle of poses, the assembly modes of one input, the
workspace's usable volume, and other working modes. Run: python python/examples/local_ik.py"""

import numpy as np

import tlpm

g = tlpm.Geometry.default()                       # or tlpm.Geometry.load("robot.toml")
print("geometry", g.fingerprint)
with tlpm.Local(g) as robot:
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    poses = np.zeros((64, 7))
    poses[:, 0], poses[:, 1], poses[:, 2], poses[:, 3] = 80 * np.cos(t), 80 * np.sin(t), 120.0, 1.0
    l, phi, status = robot.ik(poses)
    print(f"{np.count_nonzero(status == 0)} of 64 poses reachable; strokes {l.min():.1f}..{l.max():.1f} mm")
    sols = robot.fk(np.hstack([l, phi])[:1])
    used = [s for s in range(16) if not sols.slot_status[0, s] & tlpm.Status.NO_ASSEMBLY]
    print(f"the first input has {len(used)} assembly modes")
    jr = robot.jacobian(poses)
    print(f"worst condition number on the circle: {jr.cond_jdir.max():.2f}")
    l2, phi2, _ = robot.ik(poses, modes=(1, -1, 1))
    print(f"modes (1, -1, 1): phi2 differs by {np.abs(phi2[:, 1] - phi[:, 1]).max():.3f} rad at most")
w = tlpm.workspace(g, resolution=30)
print(f"usable workspace {w.usable_volume_m3:.4f} m^3, GCI {w.gci:.3f}")
assert np.count_nonzero(status == 0) > 0 and w.usable_cells > 0
