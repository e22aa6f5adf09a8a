#!/usr/bin/env python3
"""Makes the ROS bag fixtures under tests/data/ from a CARMEN log, with the independent writer
`rosbags` (pip install rosbags). Run once; the outputs are committed, tests need no Python.

    python3 tests/data/make_bags.py                       # the fixtures (office log, 300 scans)
    python3 tests/data/make_bags.py LOG.clf[.gz|.bz2] OUT  # a whole log as OUT.bag, OUT.mcap/,
                                                          # OUT.db3/ (for the README's Intel figures)

Fixtures (first 300 FLASER scans of maps/office/log.clf.gz, ranges rounded to 0.1 mm):
- office_tf.bag (ROS 1, bz2 chunks), office_tf_mcap/ (ROS 2 MCAP), office_tf_db3/ (ROS 2
  SQLite): a 270 degree laser (the 180 beams padded with 45 inf beams on each side, 1 degree
  steps from -135 degrees), mounted 0.25 m ahead of and 0.1 m left of base_link turned 0.05
  rad; odometry on /tf only (odom -> base_link), mounting on /tf_static.
- office_odom_lz4.bag (ROS 1, lz4 chunks): the log's own 180 degree laser at base_link,
  odometry on /odom (nav_msgs/Odometry) only, and a second LaserScan topic /scan_rear.
- tiny_{none,bz2,lz4}.bag, tiny_mcap/, tiny_db3/: the first 6 of those scans (270 degree
  laser, /tf, /tf_static and /odom), small seeds for the fuzz harness.
- office_short.clf: the same data as a CARMEN log (ROBOTLASER1 with the 270 degree geometry
  and the mounting): what the bags must map exactly like.
"""
import bz2
import gzip
import math
import shutil
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
MOUNT = (0.25, 0.1, 0.05)  # x, y, yaw of the laser on base_link
PAD = 45  # inf beams added on each side for the 270 degree fixture


def ros1_typestore():
    """Noetic's types plus tf2_msgs/TFMessage (which rosbags' ROS 1 store lacks)."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg('geometry_msgs/TransformStamped[] transforms', 'tf2_msgs/msg/TFMessage'))
    return ts


def open_text(path):
    raw = open(path, 'rb').read(3)
    if raw[:2] == b'\x1f\x8b':
        return gzip.open(path, 'rt')
    if raw[:3] == b'BZh':
        return bz2.open(path, 'rt')
    return open(path)


def read_flaser(path, limit=None, digits=None):
    """(ranges, odom_x, odom_y, odom_theta, ipc_ts, logger_ts) per FLASER line."""
    scans = []
    with open_text(path) as f:
        for line in f:
            p = line.split()
            if not p or p[0] != 'FLASER':
                continue
            n = int(p[1])
            ranges = [float(v) for v in p[2:2 + n]]
            if digits is not None:
                ranges = [round(r, digits) for r in ranges]
            o = [float(v) for v in p[2 + n + 3:2 + n + 6]]
            scans.append((ranges, o[0], o[1], o[2], float(p[-3]), float(p[-1])))
            if limit and len(scans) >= limit:
                break
    return scans


def stamp(ts, t):
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return ts.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)


def nanos(t):
    return int(round(t * 1e9))


def header(ts, t, frame):
    return ts.types['std_msgs/msg/Header'](seq=0, stamp=stamp(ts, t), frame_id=frame) \
        if 'seq' in ts.types['std_msgs/msg/Header'].__dataclass_fields__ \
        else ts.types['std_msgs/msg/Header'](stamp=stamp(ts, t), frame_id=frame)


def quat(ts, yaw):
    return ts.types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def vec(ts, x, y):
    return ts.types['geometry_msgs/msg/Vector3'](x=x, y=y, z=0.0)


def laser_scan(ts, t, frame, ranges, angle_min_deg, max_range):
    n = len(ranges)
    return ts.types['sensor_msgs/msg/LaserScan'](
        header=header(ts, t, frame),
        angle_min=math.radians(angle_min_deg),
        angle_max=math.radians(angle_min_deg + n - 1),
        angle_increment=math.radians(1.0),
        time_increment=0.0, scan_time=0.2, range_min=0.0, range_max=max_range,
        ranges=np.array(ranges, dtype=np.float32), intensities=np.array([], dtype=np.float32))


def tf_message(ts, t, parent, child, x, y, yaw):
    T = ts.types
    tr = T['geometry_msgs/msg/TransformStamped'](
        header=header(ts, t, parent), child_frame_id=child,
        transform=T['geometry_msgs/msg/Transform'](translation=vec(ts, x, y), rotation=quat(ts, yaw)))
    return T['tf2_msgs/msg/TFMessage'](transforms=[tr])


def odometry(ts, t, x, y, yaw):
    T = ts.types
    pose = T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0), orientation=quat(ts, yaw))
    twist = T['geometry_msgs/msg/Twist'](linear=vec(ts, 0.0, 0.0), angular=vec(ts, 0.0, 0.0))
    return T['nav_msgs/msg/Odometry'](
        header=header(ts, t, 'odom'), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist, covariance=np.zeros(36)))


def messages(ts, scans, wide, with_tf, with_odom, rear=False):
    """(topic, msgtype, log_time_ns, message) in recording order."""
    out = []
    inf = float('inf')
    for i, (ranges, x, y, th, t, lt) in enumerate(scans):
        log = nanos(lt)
        if i == 0 and with_tf and wide:
            out.append(('/tf_static', 'tf2_msgs/msg/TFMessage', log, tf_message(ts, t, 'base_link', 'laser', *MOUNT)))
        if with_tf:
            out.append(('/tf', 'tf2_msgs/msg/TFMessage', log, tf_message(ts, t, 'odom', 'base_link', x, y, th)))
        if with_odom:
            out.append(('/odom', 'nav_msgs/msg/Odometry', log, odometry(ts, t, x, y, th)))
        if wide:
            msg = laser_scan(ts, t, 'laser', [inf] * PAD + ranges + [inf] * PAD, -90.0 - PAD, 81.83)
        else:
            msg = laser_scan(ts, t, 'base_link', ranges, -90.0, 81.83)
        out.append(('/scan', 'sensor_msgs/msg/LaserScan', log, msg))
        if rear:
            out.append(('/scan_rear', 'sensor_msgs/msg/LaserScan', log, msg))
    return out


def write_ros1(path, msgs, compression):
    ts = ros1_typestore()
    path.unlink(missing_ok=True)
    w = Writer1(path)
    if compression is not None:
        w.set_compression(compression)
    with w:
        conns = {}
        for topic, msgtype, log, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], log, ts.serialize_ros1(msg, msgtype))


def write_ros2(path, msgs, plugin):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    shutil.rmtree(path, ignore_errors=True)
    with Writer2(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, log, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], log, ts.serialize_cdr(msg, msgtype))


def robotlaser_line(ranges, x, y, th, t, lt):
    """The 270 degree scan with the mounting, as CARMEN ROBOTLASER1."""
    inf = float('inf')
    beams = [inf] * PAD + ranges + [inf] * PAD
    lx = x + math.cos(th) * MOUNT[0] - math.sin(th) * MOUNT[1]
    ly = y + math.sin(th) * MOUNT[0] + math.cos(th) * MOUNT[1]
    lth = th + MOUNT[2]
    start, res = math.radians(-90.0 - PAD), math.radians(1.0)
    fields = ['ROBOTLASER1', 0, repr(start), repr(res * (len(beams) - 1)), repr(res), 81.83, 0, 0, len(beams)]
    fields += [repr(r) for r in beams] + [0]
    fields += [repr(v) for v in (lx, ly, lth, x, y, th)] + [0, 0, 0, 0, 0, repr(t), 'fixture', repr(lt)]
    return ' '.join(str(f) for f in fields)


def fixtures():
    log = HERE.parent.parent / 'maps' / 'office' / 'log.clf.gz'
    scans = read_flaser(log, limit=300, digits=4)
    ts1 = ros1_typestore()
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    write_ros1(HERE / 'office_tf.bag', messages(ts1, scans, True, True, False), Writer1.CompressionFormat.BZ2)
    write_ros1(HERE / 'office_odom_lz4.bag', messages(ts1, scans, False, False, True, rear=True),
               Writer1.CompressionFormat.LZ4)
    write_ros2(HERE / 'office_tf_mcap', messages(ts2, scans, True, True, False), StoragePlugin.MCAP)
    write_ros2(HERE / 'office_tf_db3', messages(ts2, scans, True, True, False), StoragePlugin.SQLITE3)
    tiny = scans[:6]
    for name, c in (('none', None), ('bz2', Writer1.CompressionFormat.BZ2), ('lz4', Writer1.CompressionFormat.LZ4)):
        write_ros1(HERE / f'tiny_{name}.bag', messages(ts1, tiny, True, True, True), c)
    write_ros2(HERE / 'tiny_mcap', messages(ts2, tiny, True, True, True), StoragePlugin.MCAP)
    write_ros2(HERE / 'tiny_db3', messages(ts2, tiny, True, True, True), StoragePlugin.SQLITE3)
    with open(HERE / 'office_short.clf', 'w') as f:
        f.write('# the first 300 scans of maps/office/log.clf.gz as tests/data/make_bags.py puts them in the bags\n')
        for s in scans:
            f.write(robotlaser_line(*s) + '\n')


def whole_log(log, out):
    """A whole CARMEN log's FLASER scans at base_link, odometry on /tf, in all three formats."""
    scans = read_flaser(log)
    ts1 = ros1_typestore()
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    write_ros1(Path(out + '.bag'), messages(ts1, scans, False, True, False), Writer1.CompressionFormat.LZ4)
    write_ros2(Path(out + '.mcap'), messages(ts2, scans, False, True, False), StoragePlugin.MCAP)
    write_ros2(Path(out + '.db3'), messages(ts2, scans, False, True, False), StoragePlugin.SQLITE3)


if __name__ == '__main__':
    if len(sys.argv) == 3:
        whole_log(sys.argv[1], sys.argv[2])
    else:
        fixtures()
