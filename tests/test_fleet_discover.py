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


def test_loose_mcaps_named_like_their_folder_are_bags_each_and_split_files_one(tmp_path):
    """Found from outside (session 17): three loose files loose_clean/_delay/_heavy.mcap in a folder
    ``loose`` were read as one bag (their names start with the folder's). Only rosbag2's split
    files NAME_<n>.mcap make a directory without metadata.yaml one bag."""
    loose = tmp_path / "fleet" / "loose"
    loose.mkdir(parents=True)
    for name in ("loose_clean.mcap", "loose_delay.mcap", "loose_2b.mcap.zstd"):
        (loose / name).write_bytes(b"x")
    crashed = tmp_path / "fleet" / "crashed"  # a recorder killed before metadata.yaml: split files
    crashed.mkdir()
    for name in ("crashed_0.mcap", "crashed_1.mcap"):
        (crashed / name).write_bytes(b"x")
    bags, problems = find_bags([tmp_path / "fleet"])
    assert not problems
    assert sorted(str(b.path.relative_to(tmp_path / "fleet")) for b in bags) == [
        "crashed", "loose/loose_2b.mcap.zstd", "loose/loose_clean.mcap", "loose/loose_delay.mcap"]


def test_a_glob_over_mcap_files_names_each_bag_directory_once(tmp_path):
    """'fleet/**/*.mcap' (the README's glob form) matches the files inside rosbag2 directories too:
    each stands for its directory (with its metadata), so a bag is not diagnosed twice under two
    hashes (found from outside, session 17)."""
    drive = tmp_path / "fleet" / "car_b" / "drive01"
    drive.mkdir(parents=True)
    (drive / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (drive / "drive01_0.mcap").write_bytes(b"x")
    (drive / "drive01_1.mcap").write_bytes(b"x")
    (tmp_path / "fleet" / "other.mcap").write_bytes(b"x")
    by_glob, problems = find_bags([f"{tmp_path}/fleet/**/*.mcap"])
    by_folder, _ = find_bags([tmp_path / "fleet"])
    assert not problems
    assert [b.path for b in by_glob] == [b.path for b in by_folder] == [
        drive.resolve(), (tmp_path / "fleet" / "other.mcap").resolve()]
    named, _ = find_bags([drive / "drive01_1.mcap"])  # one of its files, named alone: the bag
    assert [b.path for b in named] == [drive.resolve()]


def test_a_bare_mcap_copied_out_of_its_bag_directory_is_the_same_bag(tmp_path):
    """Found from outside (session 26): ``loose/lone.mcap``, a byte copy of a rosbag2 directory's
    only file, was diagnosed and counted twice (the hash took metadata.yaml and the names in)."""
    from tire_start_ros.fleet.discover import content_hash

    drive = tmp_path / "drive"
    drive.mkdir()
    (drive / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (drive / "drive_0.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 10)
    lone = tmp_path / "lone.mcap"
    lone.write_bytes((drive / "drive_0.mcap").read_bytes())
    assert content_hash(lone) == content_hash(drive)
    changed = tmp_path / "changed.mcap"
    changed.write_bytes(lone.read_bytes()[:-1] + b"\x00")
    assert content_hash(changed) != content_hash(lone)
    split = tmp_path / "split"  # the same bytes cut into two files are another recording's layout
    split.mkdir()
    data = lone.read_bytes()
    (split / "split_0.mcap").write_bytes(data[:100])
    (split / "split_1.mcap").write_bytes(data[100:])
    assert content_hash(split) != content_hash(lone)


def test_the_summary_says_what_an_unknown_vehicle_is():
    """Found from outside (session 28): bags with no vehicle in their metadata and no vehicle
    namespace were listed under "(unknown)" with nothing to say why."""
    from tire_start_ros.fleet.summary import UNKNOWN_VEHICLE, format_text

    doc = {"bags": 2, "diagnosed": 2, "failed": 0, "failures_by_reason": {}, "causes": {"none": 2},
           "causes_per_vehicle": {UNKNOWN_VEHICLE: {"none": 1}, "car_a": {"none": 1}}, "fit_percent": {},
           "worst_bags": [], "replays": {"bags": 0, "errors": 0}}
    text = format_text(doc)
    assert "(unknown): bags whose metadata names no vehicle (rosbag2 custom_data vehicle=)" in text, text
    doc["causes_per_vehicle"] = {"car_a": {"none": 2}}
    assert "names no vehicle" not in format_text(doc)
