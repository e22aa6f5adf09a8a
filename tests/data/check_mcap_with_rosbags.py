#!/usr/bin/env python3
"""Checks that the independent reader `rosbags` reads an MCAP bag written by `gridslam convert`
and finds in it every scan and pose of the CARMEN log it came from (FLASER logs).

    gridslam convert LOG.clf[.gz|.bz2] -o OUT.mcap
    python3 tests/data/check_mcap_with_rosbags.py OUT.mcap LOG.clf[.gz|.bz2]
"""
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_bags import read_flaser  # noqa: E402


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def main(mcap, log):
    scans = read_flaser(log)
    got = {'/scan': [], '/odom': [], '/tf': [], '/tf_static': []}
    with AnyReader([Path(mcap)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for conn, _t, raw in r.messages():
            got[conn.topic].append(r.deserialize(raw, conn.msgtype))
    assert len(got['/scan']) == len(scans), (len(got['/scan']), len(scans))
    assert len(got['/odom']) == len(got['/tf']) == len(scans)
    worst_range = worst_pose = worst_t = 0.0
    for s, m, o, tf in zip(scans, got['/scan'], got['/odom'], got['/tf']):
        ranges, x, y, th, t, _ = s
        worst_range = max(worst_range, float(np.max(np.abs(m.ranges.astype(np.float64) - np.array(ranges)))))
        for p, q in ((o.pose.pose.position, o.pose.pose.orientation),
                     (tf.transforms[0].transform.translation, tf.transforms[0].transform.rotation)):
            dth = abs(math.remainder(yaw(q) - th, 2 * math.pi))
            worst_pose = max(worst_pose, abs(p.x - x), abs(p.y - y), dth)
        st = m.header.stamp
        worst_t = max(worst_t, abs(st.sec + st.nanosec * 1e-9 - t))
        assert m.header.frame_id == 'laser' and tf.transforms[0].child_frame_id == 'base_link'
    print(f"rosbags read {len(got['/scan'])} LaserScan, {len(got['/odom'])} Odometry, "
          f"{len(got['/tf'])} /tf and {len(got['/tf_static'])} /tf_static messages; "
          f"largest difference to the log: range {worst_range:.2e} m (float32), "
          f"pose {worst_pose:.2e}, stamp {worst_t:.2e} s")


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2])
