"""The environment `salt` gives every node process."""

import subprocess
import sys
from pathlib import Path

from salt_bringup.domain import FASTDDS_PROFILE, DomainLease, ros_environment


def test_loopback_discovery_own_domain_and_one_blas_thread(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")  # the user's choice wins
    env = ros_environment(123, "10.0.0.2")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "123" and env["ROS_STATIC_PEERS"] == "10.0.0.2"
    assert env["OPENBLAS_NUM_THREADS"] == "1" and env["MKL_NUM_THREADS"] == "1"
    assert env["OMP_NUM_THREADS"] == "4"


def test_fast_dds_gets_the_discovery_profile_unless_the_user_has_one(monkeypatch):
    for name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(name, raising=False)
    assert ros_environment(5)["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    assert FASTDDS_PROFILE.is_file()
    monkeypatch.setenv("FASTDDS_DEFAULT_PROFILES_FILE", "/etc/mine.xml")
    env = ros_environment(5)
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env and env["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/mine.xml"
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment(5)


NODE_UP = ("import rclpy; rclpy.init(); node = rclpy.create_node('profile_check'); print('up'); "
           "node.destroy_node(); rclpy.shutdown()")


def _start_a_node(profile: Path) -> tuple[int, str]:
    """(exit code, output): Fast DDS prints its XML errors on stdout."""
    lease = DomainLease()
    try:
        env = dict(ros_environment(lease.domain_id), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
        run = subprocess.run([sys.executable, "-c", NODE_UP], env=env, capture_output=True, text=True, timeout=60)
        return run.returncode, run.stdout + run.stderr
    finally:
        lease.release()


def test_fast_dds_parses_the_profile(tmp_path):
    code, output = _start_a_node(FASTDDS_PROFILE)
    assert code == 0 and "up" in output
    assert "XMLPARSER" not in output and "Error" not in output, output
    # the check sees a profile Fast DDS refuses
    broken = tmp_path / "broken.xml"
    text = FASTDDS_PROFILE.read_text()
    broken.write_text(text.replace("<leaseAnnouncement><sec>0</sec>", "<leaseAnnouncement><sec>zz</sec>"))
    assert "XMLPARSER" in _start_a_node(broken)[1]
