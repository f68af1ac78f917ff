"""The arm's dimensions, clearances and tolerances: one place for the motion planner and the
physics model (``reconfig.physics`` imports these; the arm imports nothing of physics), in the
spirit of mujoco_playground's per-robot ``*_constants.py``. Link lengths and joint limits are in
``kinematics`` (DESIGN, arm geometry)."""

#: Radius of the link capsules L1..L4 (module edges), in handling's collision test and the MuJoCo model.
ARM_RADIUS = 0.1
#: Penetration (module edges) above which a link or the carried module counts as colliding.
PENETRATION_TOL = 0.02
#: Distance (module edges) the tool approaches and lifts off a face before and after latching.
LATCH_CLEARANCE = 0.3
#: Distance the carried module moves straight out of its cell and into the target cell.
PULL_DISTANCE = 1.0
#: Seconds the arm holds still while a docking interface latches or unlatches.
LATCH_TIME = 0.5
#: Largest joint change between two collision checks of the carried module (rad).
CARRY_STEP = 0.02
#: Overlap below this depth counts as touching, not collision (module edges).
CONTACT_TOLERANCE = 1e-6
#: The tool plate, a disc on the tool behind the tool frame: radius and half-thickness.
PLATE_RADIUS = 0.3
PLATE_HALF = 0.02
#: Parts of the arm, and the module it holds, that can collide with each other (links
#: "link1".."link4", the tool plate "tool", the held module "module"); every other pair touches
#: by design (chain neighbours at their joints, L4 and the plate against the held module).
SELF_COLLIDING = (
    ("link1", "link3"), ("link1", "link4"), ("link2", "link4"),
    ("link1", "tool"), ("link2", "tool"), ("link3", "tool"),
    ("link1", "module"), ("link2", "module"), ("link3", "module"),
)
