"""The rig's copy of the conventions (softwrist_rig must not import softwrist) agrees with ours."""

import softwrist._conventions as ours
import softwrist_rig._conventions as rig


def test_rig_conventions_agree():
    assert dict(rig.DIRECTIONS) == dict(ours.DIRECTIONS)
    assert dict(rig.OPPOSITE_DIRECTIONS) == dict(ours.OPPOSITE_DIRECTIONS)
    assert tuple(rig.FEATURE_ORDER) == tuple(ours.FEATURE_ORDER)
    for d, (plane, sign) in ours.DIRECTIONS.items():
        assert ours.DIRECTIONS[ours.OPPOSITE_DIRECTIONS[d]] == (plane, -sign)
