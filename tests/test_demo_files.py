import numpy as np
import pytest

from learner.demonstration import Demonstration
from learner.errors import DemonstrationError
from learner.io.demo_files import (
    demonstration_columns,
    read_demo_set,
    read_demo_sets,
    read_demonstration,
    write_demonstration,
)

HEADER = "t,effector.x,effector.y,contact\n"


def write(folder, text, name="demo.csv"):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


# --------------------------------------------------------------------------------------------
# reading valid files


def test_reads_minimal_file_by_hand(tmp_path):
    path = write(tmp_path / "reach", HEADER + "0,1,2,0\n0.5,1.5,2.5,1\n")
    demo = read_demonstration(path)
    assert demo.name == "demo"
    assert demo.label == "reach"
    assert demo.path == str(path)
    assert demo.t.tolist() == [0.0, 0.5]
    assert demo.effector.tolist() == [[1.0, 2.0], [1.5, 2.5]]
    assert demo.contact.dtype == np.int8
    assert demo.contact.tolist() == [0, 1]
    assert demo.objects == []
    assert demo.orientations == {}
    assert demo.dim == 2


def test_label_argument_overrides_folder_name(tmp_path):
    path = write(tmp_path / "reach", HEADER + "0,1,2,0\n1,1,2,0\n")
    assert read_demonstration(path, label="other").label == "other"


def test_reads_3d_objects_yaw_and_normalises_quaternions(tmp_path):
    text = (
        "contact,box.z,box.y,box.x,box.yaw,t,effector.x,effector.y,effector.z,"
        "effector.qw,effector.qx,effector.qy,effector.qz\n"
        "0,3,2,1,0.25,0,7,8,9,2,0,0,0\n"
        "1,3,2,1,0.5,0.1,7,8,9.5,0,3,0,4\n"
    )
    demo = read_demonstration(write(tmp_path / "pick", text))
    assert demo.dim == 3
    assert demo.objects == ["box"]
    assert demo.positions["box"].tolist() == [[1, 2, 3], [1, 2, 3]]
    assert demo.effector.tolist() == [[7, 8, 9], [7, 8, 9.5]]
    assert demo.orientation_kind("box") == "yaw"
    assert demo.orientations["box"].tolist() == [0.25, 0.5]
    assert demo.orientation_kind("effector") == "quaternion"
    # (2, 0, 0, 0) / 2 and (0, 3, 0, 4) / 5
    assert demo.orientations["effector"].tolist() == [[1, 0, 0, 0], [0, 0.6, 0, 0.8]]


def test_tolerates_spaces_bom_crlf_and_blank_lines(tmp_path):
    text = "\ufeff t , effector.x ,effector.y, contact\r\n0, 1 ,2,0\r\n\r\n1,2,3, 1.0 \r\n\r\n"
    demo = read_demonstration(write(tmp_path / "s", text))
    assert demo.t.tolist() == [0.0, 1.0]
    assert demo.effector.tolist() == [[1, 2], [2, 3]]
    assert demo.contact.tolist() == [0, 1]


def test_reads_a_thousand_rows(tmp_path):
    n = 1000
    rows = "".join(
        f"{0.01 * k!r},{float(np.sin(k))!r},{float(np.cos(k))!r},{int(k > 500)}\n" for k in range(n)
    )
    demo = read_demonstration(write(tmp_path / "s", HEADER + rows))
    assert demo.n_samples == n
    assert demo.effector[7].tolist() == [np.sin(7), np.cos(7)]
    assert int(demo.contact.sum()) == 499


# --------------------------------------------------------------------------------------------
# malformed files: one message naming file, line and column

T2 = "0,1,2,0\n0.1,1,2,0\n"

MALFORMED = [
    ("empty file", "", 1, None, "empty file"),
    ("only blank lines", "\n\n  \n", 1, None, "empty file"),
    ("no header", "0,1,2,0\n0.1,1,2,0\n", 1, "0", "no header row"),
    ("missing t", "effector.x,effector.y,contact\n1,2,0\n1,2,0\n", 1, "t", "time column"),
    ("missing contact", "t,effector.x,effector.y\n0,1,2\n1,1,2\n", 1, "contact", "'contact'"),
    ("missing effector", "t,box.x,box.y,contact\n" + T2, 1, "effector.x", "robot's point"),
    (
        "unknown component",
        "t,effector.x,effector.y,effector.w,contact\n",
        1,
        "effector.w",
        "unknown column",
    ),
    (
        "unknown bare column",
        "t,effector.x,effector.y,speed,contact\n",
        1,
        "speed",
        "unknown column",
    ),
    (
        "bad point name",
        "t,effector.x,effector.y,my box.x,my box.y,contact\n",
        1,
        "my box.x",
        "unknown column",
    ),
    ("empty header cell", "t,effector.x,,effector.y,contact\n", 1, "#3", "is empty"),
    (
        "duplicate column",
        "t,effector.x,effector.y,effector.x,contact\n",
        1,
        "effector.x",
        "duplicate column: header cells 2 and 4",
    ),
    (
        "x without y",
        "t,effector.x,effector.y,box.x,contact\n",
        1,
        "box.y",
        "'box.x' has no matching 'box.y'",
    ),
    (
        "y without x",
        "t,effector.x,effector.y,box.y,contact\n",
        1,
        "box.x",
        "'box.y' has no matching 'box.x'",
    ),
    ("z alone", "t,effector.x,effector.y,box.z,contact\n", 1, "box.z", "no position"),
    ("yaw alone", "t,effector.x,effector.y,box.yaw,contact\n", 1, "box.yaw", "no position"),
    (
        "z on some points only",
        "t,effector.x,effector.y,effector.z,box.x,box.y,contact\n",
        1,
        "box.z",
        "same dimension",
    ),
    (
        "half a quaternion",
        "t,effector.x,effector.y,effector.qw,effector.qx,contact\n",
        1,
        "effector.qy",
        "incomplete quaternion",
    ),
    (
        "three of four quaternion parts",
        "t,effector.x,effector.y,effector.qx,effector.qy,effector.qz,contact\n",
        1,
        "effector.qw",
        "incomplete quaternion",
    ),
    (
        "yaw and quaternion",
        "t,effector.x,effector.y,effector.yaw,effector.qw,effector.qx,"
        "effector.qy,effector.qz,contact\n",
        1,
        "effector.yaw",
        "both a yaw and a quaternion",
    ),
    (
        "too few cells",
        HEADER + "0,1,2,0\n0.1,1\n",
        3,
        "effector.y",
        "too few cells: the row has 2, the header has 4",
    ),
    (
        "too many cells",
        HEADER + "0,1,2,0,9\n0.1,1,2,0\n",
        2,
        "#5",
        "too many cells: the row has 5, the header has 4",
    ),
    ("not a number", HEADER + "0,1,2,0\n0.1,abc,2,0\n", 3, "effector.x", "'abc' is not a number"),
    ("empty cell", HEADER + "0,1,2,0\n0.1,1,,0\n", 3, "effector.y", "empty cell is not a number"),
    ("row of empty cells", HEADER + "0,1,2,0\n , ,,\n", 3, "t", "empty cell is not a number"),
    ("NaN", HEADER + "0,nan,2,0\n0.1,1,2,0\n", 2, "effector.x", "'nan' is not a finite number"),
    ("infinity", HEADER + "0,1,2,0\n0.1,1,-inf,0\n", 3, "effector.y", "'-inf' is not a finite"),
    ("infinite time", HEADER + "0,1,2,0\ninf,1,2,0\n", 3, "t", "not a finite number"),
    (
        "repeated time",
        HEADER + "0,1,2,0\n0.1,1,2,0\n0.1,1,2,0\n",
        4,
        "t",
        "t = 0.1 is not greater than the previous t = 0.1",
    ),
    ("decreasing time", HEADER + "0,1,2,0\n-1,1,2,0\n", 3, "t", "strictly increasing"),
    ("contact 2", HEADER + "0,1,2,0\n0.1,1,2,2\n", 3, "contact", "contact is '2', expected 0"),
    ("contact 0.5", HEADER + "0,1,2,0.5\n0.1,1,2,1\n", 2, "contact", "'0.5', expected 0 or 1"),
    ("header only", HEADER, 1, "t", "no samples after the header"),
    ("one sample", HEADER + "0,1,2,0\n", 2, "t", "only 1 sample"),
    (
        "zero quaternion",
        "t,effector.x,effector.y,effector.qw,effector.qx,effector.qy,effector.qz,"
        "contact\n0,1,2,1,0,0,0,0\n0.1,1,2,0,0,0,0,0\n",
        3,
        "effector.qw",
        "too close to zero",
    ),
    ("unterminated quote", HEADER + '0,1,2,0\n0.1,"1,2,0\n', 3, None, "malformed CSV"),
]


@pytest.mark.parametrize(
    ("text", "line", "column", "reason"),
    [case[1:] for case in MALFORMED],
    ids=[case[0] for case in MALFORMED],
)
def test_malformed_file_names_file_line_and_column(tmp_path, text, line, column, reason):
    path = write(tmp_path / "set", text)
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path)
    err = info.value
    assert err.path == str(path)
    assert err.line == line
    assert err.column == column
    assert reason in err.reason
    message = str(err)
    assert message.startswith(f"{path}, line {line}")
    if column is not None:
        assert f"column {column!r}" in message
    assert message.count(":") >= 1 and "\n" not in message


def test_non_utf8_file_names_the_line(tmp_path):
    path = write(tmp_path / "s", HEADER.encode() + b"0,1,2,0\n0.1,\xff,2,0\n")
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path)
    assert info.value.line == 3
    assert "not UTF-8" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(DemonstrationError, match="cannot read the file"):
        read_demonstration(tmp_path / "nope.csv")


# --------------------------------------------------------------------------------------------
# writing


def make_demo(n=5, dim=2, seed=0, orientations=True):
    rng = np.random.default_rng(seed)
    positions = {
        "effector": rng.normal(size=(n, dim)),
        "zbin": rng.normal(size=(n, dim)) * 1e-300,
        "box": rng.normal(size=(n, dim)) * 1e12,
    }
    ori = {}
    if orientations:
        q = rng.normal(size=(n, 4))
        ori = {"effector": q / np.linalg.norm(q, axis=1, keepdims=True), "box": rng.normal(size=n)}
    return Demonstration(
        name="d",
        label="pick",
        t=np.cumsum(rng.uniform(0.01, 0.1, size=n)) + 0.1 + 0.2,
        positions=positions,
        contact=np.array([0, 1, 1, 0, 0][:n] + [0] * max(0, n - 5), dtype=np.int8),
        orientations=ori,
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_write_then_read_is_exact(tmp_path, dim):
    demo = make_demo(dim=dim)
    path = tmp_path / "pick" / "d.csv"
    write_demonstration(path, demo)
    back = read_demonstration(path)
    assert back.name == "d" and back.label == "pick"
    assert np.array_equal(back.t, demo.t)
    assert set(back.positions) == set(demo.positions)
    for k, v in demo.positions.items():
        assert np.array_equal(back.positions[k], v), k
    assert set(back.orientations) == set(demo.orientations)
    for k, v in demo.orientations.items():
        assert np.array_equal(back.orientations[k], v), k
    assert np.array_equal(back.contact, demo.contact)


def test_write_column_order(tmp_path):
    demo = make_demo(dim=3)
    path = tmp_path / "d.csv"
    write_demonstration(path, demo)
    header = path.read_text().splitlines()[0]
    assert header == (
        "t,effector.x,effector.y,effector.z,effector.qw,effector.qx,effector.qy,effector.qz,"
        "box.x,box.y,box.z,box.yaw,zbin.x,zbin.y,zbin.z,contact"
    )
    assert demonstration_columns(demo) == header.split(",")


def test_write_hand_example(tmp_path):
    demo = Demonstration(
        name="d",
        label="l",
        t=np.array([0.0, 0.1]),
        positions={"effector": np.array([[1.0, 2.0], [3.0, 0.30000000000000004]])},
        contact=np.array([0, 1], dtype=np.int8),
    )
    path = tmp_path / "d.csv"
    write_demonstration(path, demo)
    assert path.read_text() == HEADER + "0.0,1.0,2.0,0\n0.1,3.0,0.30000000000000004,1\n"


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"positions": {"box": np.zeros((2, 2))}}, "no positions of the robot's point"),
        ({"t": np.array([0.0, 0.0])}, "not strictly increasing"),
        ({"contact": np.array([0, 3], dtype=np.int8)}, "other than 0 and 1"),
        ({"positions": {"effector": np.zeros((2, 2)), "b": np.zeros((2, 3))}}, "dimensions"),
        ({"positions": {"effector": np.array([[0.0, np.nan], [0, 0]])}}, "non-finite"),
        ({"orientations": {"effector": np.zeros((2, 4))}}, "near-zero norm"),
        ({"orientations": {"ghost": np.zeros(2)}}, "has no positions"),
        ({"positions": {"effector": np.zeros((2, 2)), "a.b": np.zeros((2, 2))}}, "invalid point"),
    ],
)
def test_write_rejects_invalid_demonstration_and_writes_nothing(tmp_path, change, reason):
    base = {
        "name": "d",
        "label": "l",
        "t": np.array([0.0, 1.0]),
        "positions": {"effector": np.zeros((2, 2))},
        "contact": np.zeros(2, dtype=np.int8),
    }
    demo = Demonstration(**{**base, **change})
    path = tmp_path / "d.csv"
    with pytest.raises(DemonstrationError, match=reason) as info:
        write_demonstration(path, demo)
    assert info.value.path == str(path)
    assert not path.exists()


# --------------------------------------------------------------------------------------------
# demonstration sets


def test_read_demo_set_sorted_with_folder_label(tmp_path):
    folder = tmp_path / "move_left"
    for name in ("b", "a", "c"):
        write(folder, HEADER + "0,1,2,0\n1,1,2,0\n", f"{name}.csv")
    write(folder, "not a demo", "notes.txt")
    demos = read_demo_set(folder)
    assert [d.name for d in demos] == ["a", "b", "c"]
    assert {d.label for d in demos} == {"move_left"}


def test_read_demo_set_errors(tmp_path):
    with pytest.raises(DemonstrationError, match="not a folder"):
        read_demo_set(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DemonstrationError, match=r"no demonstration files \(\*\.csv\)"):
        read_demo_set(tmp_path / "empty")


def test_read_demo_set_rejects_files_with_other_points(tmp_path):
    folder = tmp_path / "s"
    write(folder, HEADER + "0,1,2,0\n1,1,2,0\n", "a.csv")
    write(
        folder, "t,effector.x,effector.y,box.x,box.y,contact\n0,1,2,3,4,0\n1,1,2,3,4,0\n", "b.csv"
    )
    with pytest.raises(DemonstrationError) as info:
        read_demo_set(folder)
    assert info.value.path == str(folder / "b.csv")
    assert "[box, effector] differ from those of a.csv: [effector]" in str(info.value)


def test_read_demo_set_rejects_mixed_dimensions(tmp_path):
    folder = tmp_path / "s"
    write(folder, HEADER + "0,1,2,0\n1,1,2,0\n", "a.csv")
    write(folder, "t,effector.x,effector.y,effector.z,contact\n0,1,2,3,0\n1,1,2,3,0\n", "b.csv")
    with pytest.raises(DemonstrationError, match=r"3-D but a\.csv has 2-D"):
        read_demo_set(folder)


def test_read_demo_sets(tmp_path):
    for label in ("to_bin", "left"):
        write(tmp_path / label, HEADER + "0,1,2,0\n1,1,2,0\n", "x.csv")
    (tmp_path / "no_csv_here").mkdir()
    write(tmp_path / ".hidden", HEADER + "0,1,2,0\n1,1,2,0\n", "x.csv")
    sets = read_demo_sets(tmp_path)
    assert list(sets) == ["left", "to_bin"]
    assert sets["left"][0].label == "left"


def test_read_demo_sets_errors(tmp_path):
    with pytest.raises(DemonstrationError, match="not a folder"):
        read_demo_sets(tmp_path / "missing")
    (tmp_path / "empty_label").mkdir()
    with pytest.raises(DemonstrationError, match="no demonstration sets"):
        read_demo_sets(tmp_path)
    write(tmp_path / "bad", HEADER + "0,1,2,0\n", "x.csv")
    with pytest.raises(DemonstrationError, match="only 1 sample"):
        read_demo_sets(tmp_path)
