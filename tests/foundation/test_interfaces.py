"""haptic_msgs builds and its codes are distinct (outcomes, event types, states)."""

from haptic_msgs.action import ExecuteGlance, IdentifyObject
from haptic_msgs.msg import ContactEvent, ControllerState, GlanceState, JointImpedanceCommand
from haptic_msgs.srv import GetSimInfo, PlaceObject, ResetSim


def constants(cls, names):
    return [getattr(cls, n) for n in names]


def test_outcome_and_state_codes_are_distinct():
    outcomes = ["SUCCESS", "HIGH_FORCE", "DEVIATION", "NO_CONTACT", "TIMEOUT", "INVALID", "BUSY",
                "ERROR", "CANCELED", "STALLED"]
    assert len(set(constants(ExecuteGlance.Result, outcomes))) == len(outcomes)
    assert len(set(constants(ContactEvent, ["TACTILE", "HIGH_FORCE", "DEVIATION"]))) == 3
    states = ["IDLE", "TO_POS", "GO_DOWN", "GO_UP", "DONE", "FAILED"]
    assert len(set(constants(GlanceState, states))) == len(states)
    ctrl = ["IDLE", "MOVING", "REACHED", "STOPPED", "ERROR"]
    assert len(set(constants(ControllerState, ctrl))) == len(ctrl)


def test_messages_carry_standard_types():
    cmd = JointImpedanceCommand(position=[0.1] * 7, stiffness=[300.0] * 7, damping=[20.0] * 7)
    assert len(cmd.position) == 7
    res = ExecuteGlance.Result()
    assert type(res.pressure).__module__.startswith("sensor_msgs")
    assert type(res.wrench).__name__ == "WrenchStamped"
    assert type(res.sensor_pose).__name__ == "PoseStamped"
    for srv in (GetSimInfo, PlaceObject, ResetSim):
        assert srv.Request() is not None and srv.Response() is not None
    for action in (ExecuteGlance, IdentifyObject):
        assert action.Goal() is not None and action.Feedback() is not None
