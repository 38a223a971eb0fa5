"""Largest frame-to-frame change of any joint rotation in each motion of a corpus (twist jumps).

    python benchmarks/twist_jumps.py CORPUS_DIR

Prints the six worst clips and how many source clips have a joint turning faster than 45 and 30
degrees per frame (mirrored copies are skipped: they have the same jumps).
"""

import json, numpy as np, sys
from warp_physdiff.motion.motion import Motion
from warp_physdiff.motion import rotations as rot
from warp_physdiff.body import skeleton
d0 = sys.argv[1]
idx = json.load(open(f'{d0}/index.json'))
worst = []
for c in idx['clips']:
    if c['mirrored']:
        continue
    m = Motion.load(f'{d0}/' + c['motion'])
    q = m.joint_quat
    d = rot.quat_angle(rot.quat_mul(rot.quat_conj(q[:-1]), q[1:]))
    j = np.unravel_index(np.argmax(d), d.shape)
    worst.append((np.degrees(d.max()), c['id'], skeleton.SMPL_JOINT_NAMES[j[1]], int(j[0])))
worst.sort(reverse=True)
for w in worst[:6]:
    print('%.1f deg' % w[0], w[1:])
print('clips with a jump > 45 deg/frame:', sum(w[0] > 45 for w in worst), '; > 30:', sum(w[0] > 30 for w in worst), 'of', len(worst))
