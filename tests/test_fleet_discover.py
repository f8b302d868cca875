"""Which paths the fleet takes as bags: rosbag2 directories whole, loose .mcap files, and the
.mcap.zstd files of rosbag2's file compression (the bag reader reads those too)."""

from __future__ import annotations

from tire_start_ros.fleet.discover import find_bags


def test_bag_directories_loose_mcaps_and_zstd_compressed_files_are_found(tmp_path):
    drive = tmp_path / "runs" / "drive_a"
    drive.mkdir(parents=True)
    (drive / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (drive / "drive_a_0.mcap.zstd").write_bytes(b"x")
    packed = tmp_path / "runs" / "drive_b"  # killed before metadata.yaml, file-compressed
    packed.mkdir()
    (packed / "drive_b_0.mcap.zstd").write_bytes(b"x")
    (tmp_path / "runs" / "loose.mcap").write_bytes(b"x")
    (tmp_path / "runs" / "loose2.mcap.zstd").write_bytes(b"x")
    (tmp_path / "runs" / "notes.txt").write_text("not a bag")
    bags, problems = find_bags([tmp_path / "runs", tmp_path / "runs" / "notes.txt", tmp_path / "nothing"])
    names = sorted(b.path.name for b in bags)
    assert names == ["drive_a", "drive_b", "loose.mcap", "loose2.mcap.zstd"]
    assert any("notes.txt: neither a bag directory nor an .mcap file" in p for p in problems)
    assert any("nothing: no such file or directory" in p for p in problems)
