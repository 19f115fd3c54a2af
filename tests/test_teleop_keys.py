"""The teleoperation keys that tilt and roll the hand: in key scripts, in the hand's
velocity, and in the key help (pure Python)."""

from btuf_cli.learning import keys, teleop


def test_tilt_and_roll_keys_are_motion_keys_of_key_scripts():
    presses = keys.parse("0.5 t 1.0\n0.5 h 0.4\n0.6 y 0.1\n2 enter\n", "s.keys")
    assert [(p.key, p.duration) for p in presses[:3]] == [("t", 1.0), ("h", 0.4), ("y", 0.1)]
    jog = teleop.jog_of({"t", "h"})
    assert jog["tilt"] == keys.SPEED["tilt"] > 0 and jog["roll"] == -keys.SPEED["roll"] < 0
    assert teleop.jog_of({"g", "y"}) == {**teleop.jog_of(set()), "tilt": -0.5, "roll": 0.5}


def test_the_key_help_lists_tilt_and_roll():
    shown = "\n".join(keys.help_lines())
    for key in "tgyh":
        assert f"    {key}  " in shown
    assert "tilt the hand" in shown and "roll the hand" in shown
