"""The environment `salt` gives every node process."""

from salt_bringup.domain import ros_environment


def test_loopback_discovery_own_domain_and_one_blas_thread(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")  # the user's choice wins
    env = ros_environment(123, "10.0.0.2")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "123" and env["ROS_STATIC_PEERS"] == "10.0.0.2"
    assert env["OPENBLAS_NUM_THREADS"] == "1" and env["MKL_NUM_THREADS"] == "1"
    assert env["OMP_NUM_THREADS"] == "4"
