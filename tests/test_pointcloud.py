"""The point-cloud writers (torchladar/pointcloud.py): LAS and PLY carry the same points and fields."""

import numpy as np
import pytest

from torchladar.pointcloud import write_las, write_ply

# three returns: one pixel with two (first and last), one with one
X, Y, Z = np.array([1.0, 1.0, 2.5]), np.array([-3.0, -3.0, 4.25]), np.array([10.125, 7.5, 0.0])
POWER_DB, NUMBER, OF = np.array([-3.0, -9.5, 0.0]), np.array([1, 2, 1]), np.array([2, 2, 1])


def test_ply_holds_every_point_with_its_return_number_and_number_of_returns(tmp_path):
    path = write_ply(tmp_path / "p.ply", X, Y, Z, POWER_DB, NUMBER, OF)
    header, body = path.read_text().split("end_header\n")
    assert "element vertex 3" in header
    names = [line.split()[-1] for line in header.splitlines() if line.startswith("property")]
    assert names == ["x", "y", "z", "intensity_db", "return_number", "number_of_returns"]
    rows = np.loadtxt(body.splitlines())
    np.testing.assert_allclose(rows[:, :4], np.column_stack([X, Y, Z, POWER_DB]), atol=5e-4)
    assert rows[:, 4].astype(int).tolist() == NUMBER.tolist() and rows[:, 5].astype(int).tolist() == OF.tolist()


def test_las_holds_the_same_points_as_the_ply(tmp_path):
    laspy = pytest.importorskip("laspy")
    points = laspy.read(write_las(tmp_path / "p.las", X, Y, Z, POWER_DB, NUMBER, OF))
    np.testing.assert_allclose(np.column_stack([points.x, points.y, points.z]), np.column_stack([X, Y, Z]), atol=1e-3)
    assert np.asarray(points.return_number).tolist() == NUMBER.tolist()
    assert np.asarray(points.number_of_returns).tolist() == OF.tolist()
    assert int(np.argmax(points.intensity)) == int(np.argmax(POWER_DB))  # 0 dB is the brightest
