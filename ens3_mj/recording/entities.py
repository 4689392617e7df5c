"""Every Rerun entity path and timeline of the project's recordings, defined once.

Evolve's recording, `python -m ens3_mj.replay` and the serial transfer's recording all name
their entities from here, and docs/rerun.md describes them; tests read the files back through
the same names. Paths are absolute (Rerun stores "robot/x" as "/robot/x" anyway).
"""

from __future__ import annotations

# -- timelines --------------------------------------------------------------------------------
GENERATION = "generation"  # evolution: one value per generation
START = "start"  # a replay: one value per start pose
STEP = "step"  # control steps of the replays, laid end to end

# -- the arena (a 2-D top view; flipped at ARENA so that north is up) --------------------------
ARENA = "/arena"
ARENA_ALL = "/arena/**"  # the arena view's contents
WALLS = "/arena/walls"
OBSTACLES = "/arena/obstacles"
LAMPS = "/arena/lamps"
LAMP_ORBIT = "/arena/lamp_orbit"
PATH = "/arena/path"  # the replayed path
START_POSE = "/arena/start"
COLLISIONS = "/arena/collisions"
ALL_PATHS = "/arena/all_paths"  # replay: the paths of every start at once
ROBOT = "/arena/robot"  # the robot's pose (Transform3D); its parts below, in the robot frame
ROBOT_BODY = "/arena/robot/body"
ROBOT_HEADING = "/arena/robot/heading"
ROBOT_WHEELS = "/arena/robot/wheels"
ROBOT_IR = "/arena/robot/ir"
ROBOT_LS = "/arena/robot/ls"

# -- the network ------------------------------------------------------------------------------
NETWORK_GRAPH = "/network/graph"
NETWORK_DRAWING = "/network_drawing"
DRAWING_BODY = "/network_drawing/body"
DRAWING_SYNAPSES = "/network_drawing/synapses"
DRAWING_SELF_LOOPS = "/network_drawing/self_loops"
DRAWING_WEIGHTS = "/network_drawing/weights"
DRAWING_NEURONS = "/network_drawing/neurons"

# -- text, statistics, behaviour --------------------------------------------------------------
SUMMARY = "/summary"
EVOLUTION = "/evolution"
EVOLUTION_FITNESS = "/evolution/fitness"  # best, mean, median below
EVOLUTION_SIZE = "/evolution/size"  # best_hidden, mean_hidden, best_synapses, mean_synapses
EVOLUTION_POPULATION = "/evolution/population"  # = evolution("population")
EVOLUTION_EVALS_PER_S = "/evolution/evals_per_s"  # = evolution("evals_per_s")
BEHAVIOUR_PROXIMITY = "/behaviour/proximity"
BEHAVIOUR_LIGHT = "/behaviour/light"
BEHAVIOUR_MOTORS = "/behaviour/motors"
BEHAVIOUR_REWARD = "/behaviour/reward"
REPLAY = "/replay"
REPLAY_FITNESS = "/replay/fitness"

# -- the serial transfer's recording (python -m ens3_mj.transfer ... out=FILE.rrd) --------------
TRANSFER_PROXIMITY = "/robot/proximity"
TRANSFER_MOTORS = "/robot/motors"
TRANSFER_LIGHT = "/robot/light"
TRANSFER_ODOMETRY_PATH = "/arena/odometry_path"
TRANSFER_SIM_PATH = "/arena/sim_path"


#: The statistics of a generation, each an entity under EVOLUTION (`evolution(name)`).
STATISTICS = ("fitness/best", "fitness/mean", "fitness/median", "size/best_hidden",
              "size/mean_hidden", "size/best_synapses", "size/mean_synapses", "population",
              "evals_per_s")


def evolution(name: str) -> str:
    """The entity of the generation statistic `name` (one of STATISTICS)."""
    if name not in STATISTICS:
        raise ValueError(f"{name!r} is not a statistic of the recording ({', '.join(STATISTICS)})")
    return f"{EVOLUTION}/{name}"
