"""pft import-bag: demonstrations from rosbag2 bags (sqlite3 and MCAP storage) the tests write."""

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from learner.io.demo_files import read_demonstration
from pft.cli import main
from pft.ros2.messages import TYPESTORE, encode, header

T = TYPESTORE.types
S = 10**9  # ns per second


def transform(parent, child, xyz, quat_wxyz=(1.0, 0.0, 0.0, 0.0), t=0.0):
    w, x, y, z = quat_wxyz
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(t, parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        ),
    )


def pose(frame, xyz, t=0.0):
    return T["geometry_msgs/msg/PoseStamped"](
        header=header(t, frame),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=xyz[0], y=xyz[1], z=xyz[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )


def tool_at(t):
    """The tool's position in the base frame at ``t`` [s]: a line along x, 0.1 m/s."""
    return (0.1 * t, 0.0, 0.3)


def connect(bag, topic, msgtype):
    return bag.add_connection(topic, msgtype, typestore=TYPESTORE)


def write_bag(path, storage, *, gripper="bool", tool_type="tf", seconds=2.0, extra=None):
    """A bag of a 2 s take at 50 Hz: tf world->base (static, base 90 deg about z at
    (1, 0, 0)) and base->tool0, the box as a PoseStamped in world, the gripper closing at 1 s.
    """
    quarter = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))  # 90 degrees about z
    with Writer(path, version=9, storage_plugin=storage) as bag:
        tf_static = bag.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=TYPESTORE)
        tf = bag.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=TYPESTORE)
        tool = bag.add_connection(
            "/tool_pose", "geometry_msgs/msg/PoseStamped", typestore=TYPESTORE
        )
        box = bag.add_connection("/box_pose", "geometry_msgs/msg/PoseStamped", typestore=TYPESTORE)
        kind = "std_msgs/msg/Bool" if gripper == "bool" else "sensor_msgs/msg/JointState"
        grip = bag.add_connection("/gripper", kind, typestore=TYPESTORE)
        t0 = 100 * S
        static = T["tf2_msgs/msg/TFMessage"](
            transforms=[transform("world", "base", (1, 0, 0), quarter)]
        )
        bag.write(tf_static, t0, encode(static))
        for k in range(int(seconds * 50) + 1):
            t = k / 50
            stamp = t0 + k * S // 50
            msg = T["tf2_msgs/msg/TFMessage"](transforms=[transform("base", "tool0", tool_at(t))])
            bag.write(tf, stamp, encode(msg))
            x, y, z = tool_at(t)
            bag.write(tool, stamp, encode(pose("world", (1 - y, x, z))))
            if k % 5 == 0:
                bag.write(box, stamp, encode(pose("world", (1.0, 0.5, 0.0))))
            holding = t >= 1.0
            if gripper == "bool":
                g = T["std_msgs/msg/Bool"](data=holding)
            else:
                g = T["sensor_msgs/msg/JointState"](
                    header=header(t),
                    name=["finger"],
                    position=np.array([0.01 if holding else 0.04]),
                    velocity=np.zeros(1),
                    effort=np.zeros(0),
                )
            bag.write(grip, stamp, encode(g))
        if extra is not None:
            extra(bag)
    return path


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_a_tf_tool_a_pose_object_and_a_bool_gripper_make_one_csv(tmp_path, storage, capsys):
    bag = write_bag(tmp_path / "take1", storage)
    out = tmp_path / "demos" / "push"
    code = main(
        ["import-bag", str(bag), "-o", str(out), "--tool", "tool0",
         "--object", "box=/box_pose", "--contact", "/gripper", "--rate", "10"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    demo = read_demonstration(out / "take1.csv")
    assert demo.label == "push" and demo.objects == ["box"]
    np.testing.assert_allclose(demo.t, np.arange(21) / 10, atol=1e-12)
    # base->tool0 (0.1 t, 0, 0.3) composed with world->base: rotated 90 deg, moved 1 m in x
    expected = np.array([[1.0, 0.1 * t, 0.3] for t in demo.t])
    np.testing.assert_allclose(demo.effector, expected, atol=1e-9)
    np.testing.assert_allclose(demo.positions["box"], [[1.0, 0.5, 0.0]] * 21, atol=1e-12)
    assert demo.contact.tolist() == [0] * 10 + [1] * 11


def test_a_posestamped_tool_and_a_jointstate_gripper(tmp_path, capsys):
    bag = write_bag(tmp_path / "take2", StoragePlugin.SQLITE3, gripper="jointstate")
    out = tmp_path / "demos" / "push"
    code = main(
        ["import-bag", str(bag / "take2.db3"), "-o", str(out), "--tool", "/tool_pose",
         "--object", "box=/box_pose", "--contact", "/gripper", "--closed-below", "0.02",
         "--rate", "10", "--orientation"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    demo = read_demonstration(out / "take2.csv")
    np.testing.assert_allclose(demo.effector[:, 0], 1.0, atol=1e-9)
    np.testing.assert_allclose(demo.effector[:, 1], 0.1 * demo.t, atol=1e-9)
    assert demo.orientation_kind("effector") == "quaternion"
    assert demo.contact.tolist() == [0] * 10 + [1] * 11


def test_several_bags_make_one_csv_each(tmp_path, capsys):
    bags = [write_bag(tmp_path / f"t{k}", StoragePlugin.MCAP) for k in range(2)]
    out = tmp_path / "demos" / "push"
    args = ["import-bag", *map(str, bags), "-o", str(out), "--tool", "tool0",
            "--object", "box=/box_pose"]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["t0.csv", "t1.csv"]
    assert read_demonstration(out / "t0.csv").contact.sum() == 0  # no --contact: never holding


def fails(args, capsys):
    """Run ``pft import-bag``; it must fail with status 2 and one line on stderr."""
    code = main(["import-bag", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1, err
    return err


def test_bad_input_is_one_line_naming_file_and_topic_and_nothing_is_written(tmp_path, capsys):
    good = write_bag(tmp_path / "good", StoragePlugin.MCAP)
    out = tmp_path / "demos" / "push"
    common = ["-o", str(out), "--object", "box=/box_pose"]

    err = fails([str(good), *common, "--tool", "tool0", "--contact", "/nope"], capsys)
    assert f"{good}: /nope: no such topic in the bag (it has: /box_pose, /gripper" in err

    err = fails([str(good), *common, "--tool", "hand"], capsys)
    assert f"{good}: tf frame 'hand': never seen in {good} (frames seen: base, tool0, world)" in err

    err = fails([str(good), *common, "--tool", "/gripper"], capsys)
    assert "/gripper: holds std_msgs/msg/Bool, expected geometry_msgs/msg/PoseStamped or " in err

    err = fails([str(good), *common, "--tool", "tool0", "--contact", "/box_pose"], capsys)
    assert "/box_pose: holds geometry_msgs/msg/PoseStamped, expected std_msgs/msg/Bool or" in err

    no_tf = tmp_path / "no_tf"
    with Writer(no_tf, version=9, storage_plugin=StoragePlugin.SQLITE3) as bag:
        c = bag.add_connection("/box_pose", "geometry_msgs/msg/PoseStamped", typestore=TYPESTORE)
        bag.write(c, S, encode(pose("world", (1, 2, 3))))
    err = fails([str(no_tf), *common, "--tool", "tool0"], capsys)
    assert f"{no_tf}: /tf: no such topic in the bag (it has: /box_pose)" in err

    # a good bag first, then a bad one: nothing is written for either
    err = fails([str(good), str(no_tf), *common, "--tool", "tool0"], capsys)
    assert not out.exists()

    missing = tmp_path / "missing.mcap"
    assert f"{missing}: no such file or folder" in fails(
        [str(missing), *common, "--tool", "x"], capsys
    )


def test_a_truncated_mcap_is_refused_unless_asked_for(tmp_path, capsys):
    from pft.recording.writer import McapWriter

    path = tmp_path / "cut.mcap"
    w = McapWriter(path)
    w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
    for k in range(30):
        msg = T["tf2_msgs/msg/TFMessage"](transforms=[transform("world", "tool0", tool_at(k / 10))])
        w.write_message("/tf", msg, 100 * S + k * S // 10)
        if k == 19:
            w.flush()
    size = path.stat().st_size
    w.close()
    path.write_bytes(path.read_bytes()[: size + 7])  # cut just after the second chunk began
    out = tmp_path / "demos" / "line"
    err = fails([str(path), "-o", str(out), "--tool", "tool0"], capsys)
    assert f"{path}: cut short: the file ends before its summary" in err
    assert "its complete chunks hold 20 messages, --truncated imports them" in err
    assert not out.exists()
    assert main(["import-bag", str(path), "-o", str(out), "--tool", "tool0", "--truncated"]) == 0
    demo = read_demonstration(out / "cut.csv")
    assert demo.t[-1] == pytest.approx(1.9)


def test_a_latched_transform_arriving_late_moves_the_earlier_samples_to_the_new_root():
    """``/tf_static``'s world -> base reaches a late subscriber after base -> tool0 (a race on the
    live bus): the take's earlier samples are composed with it, so no take mixes roots."""
    from pft.recording.demos import TakeBuilder, parse_spec

    spec = parse_spec("tool0", ["box=world_box"], None, rate=10.0)
    builder = TakeBuilder(spec, None)
    tf = T["tf2_msgs/msg/TFMessage"]
    builder.tf(0.0, tf(transforms=[transform("world", "world_box", (1.0, 0.5, 0.0))]))
    for i in range(30):
        t = 0.05 * i
        if i == 10:  # the latched transform, late, rotated 90 degrees about z
            q = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
            builder.tf(t, tf(transforms=[transform("world", "base", (1.0, 0.0, 0.0), q)]))
        builder.tf(t, tf(transforms=[transform("base", "tool0", tool_at(t))]))
    demo = builder.demonstration("take", "push", "the bus")
    # base x maps to world y: the tool at (1, 0.1 t, 0.3) from the first row on
    np.testing.assert_allclose(demo.effector[:, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(demo.effector[:, 2], 0.3, atol=1e-12)
    y = demo.effector[:, 1]
    assert np.all(np.diff(y) > 0) and 0.0 <= y[0] and y[-1] <= 0.15  # base x, now world y
