"""Duplicate, out-of-order and zero stamps are named (issue 19 item 7)."""

from salt_aggregation.stamps import StampCheck


def test_good_stamps_pass_and_bad_ones_are_named_with_both_frames():
    check = StampCheck()
    assert check.check(0, 1_000_000_000, '/t') is None
    assert check.check(1, 1_100_000_000, '/t') is None
    assert "duplicate stamp 1100000000 ns (the same as frame 1)" in check.check(2, 1_100_000_000, '/t')
    assert "50.0 ms before frame 1's" in check.check(3, 1_050_000_000, '/t')
    assert check.check(4, 1_200_000_000, '/t') is None  # later than the latest good one: fine again
    assert "stamp 0" in check.check(5, 0, '/t')
    assert check.problems == 3
