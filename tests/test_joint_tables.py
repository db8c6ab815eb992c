"""The one reader of ``time,<joint>,...`` tables: joint CSV recordings and demonstration CSV files.

``gesturecli.ingest.csvfmt.read_joint_table`` reads both (issue 25); these tests check that the
two doors (``storage.read_demonstration`` and ``csvfmt.read_joint_csv``) give the same numbers,
against values computed by hand, and that every refusal names the file and the line.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gesturecli import storage
from gesturecli.errors import InputError
from gesturecli.ingest import csvfmt


def _both(path):
    """The same table through both doors: the demonstration and the joint streams by name."""
    demo = storage.read_demonstration(path, fingerprint=False)
    streams = {s.name: s for s in csvfmt.read_joint_csv(path)}
    return demo, streams


@pytest.mark.parametrize("sep", [",", ";", "\t"])
def test_both_doors_read_the_same_numbers(tmp_path, sep):
    """Degrees, milliseconds, a preamble, comments between rows and a separator other than a comma:
    the demonstration's columns are the joint streams, and both are the hand-computed radians."""
    rows = [(0, 10.0, ""), (20, 20.5, ""), (40, -30.25, "")]
    text = ("Recorded with:,FakeLab\n# units: deg\n# gesture: wave\n"
            + sep.join(["time_ms", "l_elbow_flexion", "head_pan"]) + "\n"
            + "".join(sep.join(str(c) for c in r) + "\n" + ("# a note\n" if k == 1 else "")
                      for k, r in enumerate(rows)))
    path = tmp_path / "t.csv"
    path.write_text(text)
    demo, streams = _both(path)
    np.testing.assert_array_equal(demo.time, [0.0, 0.02, 0.04])
    expected = np.array([10.0, 20.5, -30.25]) * np.pi / 180.0
    np.testing.assert_allclose(demo.angles[:, 0], expected, rtol=1e-15)
    assert demo.joint_names == ("l_elbow_flexion", "head_pan")
    assert demo.recorded.tolist() == [True, False] and set(streams) == {"l_elbow_flexion"}
    np.testing.assert_array_equal(streams["l_elbow_flexion"].position, demo.angles[:, 0])
    np.testing.assert_array_equal(streams["l_elbow_flexion"].time, demo.time)
    assert streams["l_elbow_flexion"].place.tolist() == [5, 6, 8]  # the lines of the samples
    assert demo.gesture == "wave" and "units" not in demo.metadata  # applied, not carried along


def test_a_units_row_is_read_and_must_agree(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text("time,a,b\ns,deg,rad\n0,90,1\n1,180,2\n")
    demo, _ = _both(path)
    np.testing.assert_allclose(demo.angles, [[np.pi / 2, 1.0], [np.pi, 2.0]], rtol=1e-15)
    for text, match in [
        ("time,a\nms,rad\n0,1\n1,2\n", r"u.csv, line 2, column time: unit 'ms' disagrees with its name 'time'"),
        ("time,a\ns,m/s^2\n0,1\n1,2\n", r"u.csv, line 2, column a: unit 'm/s\^2' is not an angle"),
        ("# units: deg\ntime,a\ns,rad\n0,1\n1,2\n", r"line 3, column a: unit 'rad' disagrees with '# units: deg'"),
        ("# units: furlong\ntime,a\n0,1\n", r"line 1: '# units: furlong' must be rad or deg"),
    ]:
        path.write_text(text)
        for read in (storage.read_demonstration, csvfmt.read_joint_csv):
            with pytest.raises(InputError, match=match):
                read(path)


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,a\n0,1\n1,2,3\n2,3\n", r"line 3: 3 cells for 2 columns \(the header, line 1\)"),
        ("time,a\n0,1\n1,2,3\n", r"line 3: 3 cells for 2 columns"),  # longer: never a file cut short
        ("time,a,b\n0,1,2\n1\n2,3,4\n", r"line 3: 1 cells for 3 columns"),
        ("# c\ntime,a,,b\n0,1,2,3\n", r"line 2: column\(s\) \[3\] have no name"),
        ("time,a,a\n0,1,2\n", r"line 1: duplicate column name\(s\) \['a'\]"),
        ("time\n0\n", r"line 1: no joint columns after 'time'"),
        ("# only\nx,a\n0,1\n", r"no header line starting with a time column .*first column must be 'time'.*"
                               r"line 2 reads 'x,a'"),
        ("time,a\n0,1\n1,zz\n", r"line 3, column a: 'zz' is not a number"),
    ],
)
def test_refusals_name_the_file_and_line_through_both_doors(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    for read in (storage.read_demonstration, csvfmt.read_joint_csv):
        with pytest.raises(InputError, match="bad.csv.*" + match):
            read(path)


def test_a_short_last_row_is_dropped_with_a_warning_through_both_doors(tmp_path):
    path = tmp_path / "cut.csv"
    path.write_text("time,a,b\n0,1,2\n1,2,3\n2,3")
    for read in (storage.read_demonstration, csvfmt.read_joint_csv):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = read(path)
        messages = [str(w.message) for w in caught]
        assert any("cut.csv, line 4: incomplete last row dropped" in m for m in messages), messages
        assert any("cut.csv, line 4: the file ends without a line end" in m for m in messages), messages
        times = got.time if hasattr(got, "time") else got[0].time
        np.testing.assert_array_equal(times, [0.0, 1.0])


def test_a_written_demonstration_states_no_unit_it_does_not_hold(tmp_path):
    """Metadata ``units`` (an older reader kept ``# units: deg`` there) is not written back as a
    comment: the CSV holds radians, and the comment would make the next read convert them again."""
    path = tmp_path / "d.csv"
    path.write_text("time,a\n0,0.5\n1,1.5\n")
    demo = storage.read_demonstration(path, fingerprint=False)
    demo.metadata["units"] = "deg"
    out = tmp_path / "back.csv"
    storage.write_demonstration(demo, out)
    assert "# units" not in out.read_text()
    np.testing.assert_array_equal(storage.read_demonstration(out).angles, demo.angles)


def test_an_unknown_unrecorded_joint_names_its_comment_line(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("# gesture: wave\n# unrecorded: b, nope\ntime,a,b\n0,1,\n1,2,\n")
    with pytest.raises(InputError, match=r"d.csv, line 2: '# unrecorded:' names unknown joint 'nope'"):
        storage.read_demonstration(path)
    path.write_text("# unrecorded: b\ntime,a,b\n0,1,5\n1,2,6\n")  # listed: unrecorded even with values
    assert storage.read_demonstration(path).recorded.tolist() == [True, False]
